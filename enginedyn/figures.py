"""The paper's figures (Figs. 3-12): a registry ``name -> function`` writing PNG + CSV files.

Every figure function takes the output directory and ``fast`` (a coarse mesh and few points, for
tests: seconds instead of minutes) and returns a :class:`FigureOutput`: the files it wrote and
the numbers a reader checks against the paper. ``enginedyn figures`` runs them
(:func:`make_figures`); ``scripts/fig*.py`` call the same functions. The configs are the bundled
ones (:func:`enginedyn.data.bundled_config`), so the figures run from an installed package too.

Names: ``fig3``, ``fig4``, ``fig5``, ``fig5_rho005`` (Fig. 5 at the paper's rho_hat = 0.05, with a
lighter load), ``fig5_soft_coupling`` (the Sommerfeld jump on another system), ``sommerfeld_region`` (where
several steady states coexist, in two parameters), ``fig6``,
``fig6_fig4_shaft`` (Fig. 6's eps on Fig. 4's shaft), ``fig7``, ``fig8a`` .. ``fig8e``, ``fig9``, ``fig10``, ``fig11``, ``fig12``
(a figure with panels a, b, ... writes one PNG with all of them, except Fig. 8, whose panels
come from different analyses).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence, TextIO

import numpy as np

from .config import Config, load_config
from .data import bundled_config
from .errors import InputError
from .io.files import write_csv, write_json

P_EFF = "operating_point.mean_effective_pressure"
FAST = {"solver.intervals": 32}  # config override of the fast mode (the default is 64)


@dataclass(frozen=True)
class FigureOutput:
    """What one figure function produced.

    Attributes
    ----------
    files
        Every PNG and CSV written.
    numbers
        ``{name: value}``: the measured quantities of the figure (SI units unless the name says
        otherwise, e.g. ``_bar``), as reported in ``docs/validation.md``.
    """

    files: list[Path]
    numbers: dict[str, float] = field(default_factory=dict)

    def report(self, number_format: str = ".6g", unit: str = "") -> str:
        """The numbers, a line ``name = value [unit]`` each, then a line ``wrote FILE and FILE ...``.

        Parameters
        ----------
        number_format : str
            Format specification of the values, e.g. ``.6f``.
        unit : str
            The unit written after every value, e.g. ``rad/s``; none if empty.
        """
        after = f" {unit}" if unit else ""
        lines = [f"{key} = {value:{number_format}}{after}" for key, value in self.numbers.items()]
        return "\n".join([*lines, "wrote " + " and ".join(str(p) for p in self.files)])


def _config_path(name: str) -> Path:
    """The bundled config file ``name`` (without ``.yaml``)."""
    return bundled_config(name)


def _config(name: str, overrides: dict | None = None, fast: bool = False) -> Config:
    return load_config(_config_path(name), {**(FAST if fast else {}), **(overrides or {})})


def _subplots(*args, **kwargs):
    """``plt.subplots`` (pyplot imported when a figure is made)."""
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def _save(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` atomically and close it."""
    from .plotting import finish_figure

    finish_figure(fig, path, created=True)
    return path


def _styled(ax, x, y, stable, color, label=None, lw=1.3):
    """Plot ``y(x)`` solid where stable, dashed where unstable (runs share their end points)."""
    stable = np.asarray(stable, dtype=bool)
    edges = [0, *(np.flatnonzero(stable[1:] != stable[:-1]) + 1), len(stable)]
    for n, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        part = slice(max(lo - 1, 0), hi)
        ax.plot(x[part], y[part], "-" if stable[lo] else "--", color=color, lw=lw, label=label if n == 0 else None)


def _legend_below(ax, ncol: int = 2) -> None:
    """The legend of ``ax`` under its x-axis label, clear of the data and the tick labels."""
    ax.legend(fontsize=7, ncol=ncol, loc="upper center", bbox_to_anchor=(0.5, -0.17), frameon=False)


def _angle_axis(ax, label="crank angle [deg]"):
    ax.set_xlim(0, 720)
    ax.set_xticks(np.arange(0, 721, 90))
    ax.set_xlabel(label)
    ax.grid(alpha=0.3)


def _waveform_columns(orbits: dict[str, object], outputs: Sequence[str], samples: int = 721) -> dict[str, np.ndarray]:
    """Waveforms of several orbits on one grid of the load angle 0..720 deg (periodic interpolation)."""
    angle = np.linspace(0.0, 720.0, samples)
    cols = {"crank_angle_deg": angle}
    for name, orbit in orbits.items():
        wf = orbit.waveforms
        for output in outputs:
            cols[f"{output}_{name}"] = np.interp(angle, wf["crank_angle_deg"], wf[output], period=720.0)
    return cols


# ------------------------------------------------------------------------------------------
# Fig. 3: cylinder pressure


def pressure_diagram(config: Config, p_eff: float, beta_deg: np.ndarray) -> np.ndarray:
    """Pressure of the ideal cycle (Eq. 8) of one cylinder of ``config`` [Pa].

    Parameters
    ----------
    config
        Engine geometry and thermodynamic data (``engine`` section).
    p_eff
        Mean effective pressure [Pa].
    beta_deg
        Cycle angles [deg], 0 at the firing TDC, shape (m,).
    """
    import casadi as ca

    from .physics.cycle import cylinder_of, cylinder_pressure

    cylinder = cylinder_of(lambda key: getattr(config.engine, key))
    beta = ca.SX.sym("beta")
    pressure = ca.Function("p", [beta], [cylinder_pressure(beta, p_eff, cylinder)])
    return np.asarray(pressure.map(len(beta_deg))(np.radians(beta_deg))).ravel()


def fig3(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 3: pressure vs crank angle over the cycle for p_eff = 5 and 10 bar (bundled engine)."""
    config = _config("four_cylinder_rigid")
    beta = np.linspace(0.0, 720.0, 1441)
    cols, numbers = {"crank_angle_deg": beta}, {}
    fig, ax = _subplots(figsize=(6.5, 4))
    for p_eff, style in ((10e5, "-"), (5e5, "--")):
        p = pressure_diagram(config, p_eff, beta)
        bar = int(round(p_eff / 1e5))
        cols[f"pressure_bar_peff_{bar}"] = p / 1e5
        numbers[f"peak_pressure_bar_peff_{bar}"] = float(p.max() / 1e5)
        ax.plot(beta, p / 1e5, "k" + style, lw=1.2, label=f"p_eff = {bar} bar (peak {p.max() / 1e5:.2f} bar)")
    ax.set_ylabel("p [bar]")
    ax.set_title("Fig. 3: ideal-cycle pressure, r_c = 10, k = 1.3", fontsize=9)
    ax.legend(fontsize=8)
    _angle_axis(ax, "cycle angle [deg] (0 = firing TDC)")
    files = [_save(fig, out / "fig3.png"), write_csv(out / "fig3.csv", cols)]
    return FigureOutput(files, numbers)


# ------------------------------------------------------------------------------------------
# Figs. 4, 6, 7: frequency responses of the 2-DOF model (docs/linear_analysis.md)

FIG4_P_RANGE = (0.35e5, 4.0e5)  # p_eff [Pa] of the nonlinear branch of Fig. 4: down to omega = 0.2 (sigma = -16)
FIG4_SIGMA = (-16.0, 6.0)  # the detunings of Fig. 4: the superharmonic resonances omega ~ 1/4 .. 1/2 and omega ~ 1
FIG5_P_RANGE = (0.7e5, 4.0e5)  # p_eff [Pa] of the branch whose crossings Fig. 5 compares (omega >= 0.38)


def frequency_response_figure(out: Path, config_path: str | Path, *, sigma: tuple[float, float] = (-6.0, 6.0),
                              p_range: tuple[float, float] = FIG4_P_RANGE, max_points: int = 200,
                              samples: int = 1201, stem: str | None = None, order2: bool = False,
                              initial_speed: float | None = None) -> FigureOutput:
    """Figs. 4 and 6: order-1 twist vs detuning sigma and sigma vs p_eff, curves 1-4 of the paper.

    Parameters
    ----------
    out
        Output directory: ``<stem>.png`` and ``<stem>.csv`` (one row per point: curve, segment,
        sigma, p_eff, mean_speed, twist_amplitude, stable).
    config_path
        A 2-DOF config (``configs/fig4_two_dof_eps005.yaml``, ``configs/fig6_two_dof_eps024.yaml``).
    sigma
        Detuning range of the multiple-scales curves.
    p_range
        p_eff range of the nonlinear branch [Pa].
    max_points
        At most this many points of the nonlinear branch.
    samples
        Detuning values of the multiple-scales curves.
    stem
        File name stem (default: the config's).
    order2
        Add panel (c), the order-2 twist vs sigma (the omega ~ 1/2 resonance, where the inertia
        torque's order 2 meets the shaft mode) of curve 2 (the branch points' ``twist_order_2``)
        and curve 4 (the damped inertia response ``|X1 - X2|`` of the zero-order solution), and
        its numbers ``curve{2,4}_order2_peak_twist``, ``..._order2_sigma_at_peak``.
    initial_speed
        Start the branch from a run from this speed [rad/s] (default: from the model's own start).
    """
    from .analysis.frequency_response import constant_coefficient_curve, multiple_scales_curve, nonlinear_curve
    from .models.linearized import linearize
    from .plotting import plot_frequency_response

    config = load_config(config_path)
    model = linearize(config)
    sigmas = np.linspace(sigma[0], sigma[1], samples)
    branch = _two_dof_branch(str(config_path), tuple(p_range), max_points, initial_speed)
    curves = [multiple_scales_curve(model, sigmas, "19"), nonlinear_curve(model, branch),
              constant_coefficient_curve(model, sigmas), multiple_scales_curve(model, sigmas, "26")]
    stem = stem or Path(config_path).stem
    fig, axes = _subplots(1, 3 if order2 else 2, figsize=(16.5 if order2 else 11, 4.3))
    plot_frequency_response(curves, ax=list(axes[:2]), sigma_range=tuple(sigma), rho_per_bar=model.rho_hat(1e5))
    numbers = _order2_panel(axes[2], model, branch, curves[3], sigma) if order2 else {}
    fig.suptitle(f"{config.name} (solid stable, dashed or dotted unstable)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    png = _save(fig, out / f"{stem}.png")
    columns = {k: np.concatenate([c.columns()[k] for c in curves]) for k in curves[0].columns()}
    for curve in curves:
        inside = (curve.sigma >= sigma[0]) & (curve.sigma <= sigma[1])
        k = int(np.argmax(np.where(inside, curve.twist_amplitude, -np.inf)))
        numbers.update({f"curve{curve.number}_peak_twist": float(curve.twist_amplitude[k]),
                        f"curve{curve.number}_sigma_at_peak": float(curve.sigma[k]),
                        f"curve{curve.number}_p_eff_at_peak_bar": float(curve.p_eff[k] / 1e5)})
    return FigureOutput([png, write_csv(out / f"{stem}.csv", columns)], numbers)


def _order2_panel(ax, model, branch, curve4, sigma: tuple[float, float]) -> dict[str, float]:
    """Panel (c) of :func:`frequency_response_figure`: order-2 twist vs sigma of the nonlinear branch
    (curve 2) and of multiple scales with (26) (curve 4); solid stable, dashed unstable."""
    speed = np.array([q["mean_speed"] for q in branch.points])
    data = {2: ((speed / model.omega0 - 1.0) / model.epsilon, np.array([q["twist_order_2"] for q in branch.points]),
                np.array([q["stable"] for q in branch.points], dtype=bool)),
            4: (curve4.sigma, np.array([abs(x[0] - x[1]) for x in map(model.inertia_response, curve4.mean_speed)]),
                np.asarray(curve4.stable, dtype=bool))}
    numbers = {}
    for number, (sig, twist, stable) in data.items():
        color, lw = f"C{number - 1}", (3.0 if number == 2 else 1.0)
        alpha = 0.45 if number == 2 else 1.0
        ax.plot(sig, np.where(stable, twist, np.nan), color=color, lw=lw, alpha=alpha,
                label="2: nonlinear model" if number == 2 else "4: multiple scales, (26): |X1 - X2|")
        ax.plot(sig, np.where(stable, np.nan, twist), color=color, lw=lw, alpha=alpha, ls="--")
        inside = (sig >= sigma[0]) & (sig <= sigma[1])
        k = int(np.argmax(np.where(inside, twist, -np.inf)))
        numbers.update({f"curve{number}_order2_peak_twist": float(twist[k]),
                        f"curve{number}_order2_sigma_at_peak": float(sig[k])})
    ax.axvline(-0.5 / model.epsilon, color="0.5", ls=":", lw=0.8)
    ax.set_xlim(*sigma)
    ax.set_xlabel("detuning σ = (ω − 1)/ε (dotted: ω = 1/2)")
    ax.set_ylabel("order-2 twist amplitude [rad]")
    ax.set_title("(c) order-2 twist (ω ≈ 1/2 resonance)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return numbers


@lru_cache(maxsize=4)
def _two_dof_branch(config_path: str, p_range: tuple[float, float], max_points: int, initial_speed: float | None = None):
    """The nonlinear branch in p_eff of a 2-DOF config (Fig. 4 curve 2; shared by Figs. 4 and 5);
    with ``initial_speed`` [rad/s] its first point is polished from a 10 s run from that speed."""
    from .models import build_model
    from .solvers.continuation import continuation
    from .solvers.simulate import simulate

    guess = None
    if initial_speed is not None:
        guess = simulate(build_model(load_config(config_path, {P_EFF: p_range[0]})), 10.0, initial_speed=initial_speed,
                         dt=1e-3, progress=False)
    return continuation(load_config(config_path), P_EFF, *p_range, max_points=max_points, ds_max=0.02, guess=guess,
                        progress=False)


def fig4(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 4 (eps = 0.05): frequency response and mean speed vs p_eff, curves 1-4, from omega = 0.2
    through the superharmonic resonances to omega = 1.3 (sigma 0.01 apart)."""
    return frequency_response_figure(out, _config_path("fig4_two_dof_eps005"), sigma=FIG4_SIGMA, p_range=FIG4_P_RANGE,
                                     max_points=8 if fast else 800, samples=221 if fast else 2201, stem="fig4")


def fig6(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 6 (eps = 0.24): as Fig. 4, with the order-2 twist (panel c)."""
    return frequency_response_figure(out, _config_path("fig6_two_dof_eps024"), sigma=(-2.5, 2.5),
                                     p_range=(0.7e5, 30e5), max_points=8 if fast else 400,
                                     samples=201 if fast else 1201, stem="fig6", order2=True)


def fig6_fig4_shaft(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 6's eps = 0.24 on Fig. 4's shaft (zeta0 = 0.05, omega0 = 1000 rad/s): against Fig. 4
    only eps changes."""
    return frequency_response_figure(out, _config_path("fig6_two_dof_eps024_fig4_shaft"), sigma=(-2.5, 2.5),
                                     p_range=(1.0e5, 12e5), max_points=8 if fast else 400,
                                     samples=201 if fast else 1201, stem="fig6_fig4_shaft", order2=True,
                                     initial_speed=900.0)


FIG7_ZETA0 = (0.03, 0.05, 0.10)
FIG7_DELTA0 = (0.0, 2.0e-6, 5.0e-6)  # N m s^2: delta0 omega0^2 = 0, 2, 5 N m against 3 N m of the rest of the load
FIG7_LINEAR_TWIST = 0.2  # rad: a peak twist above this is marked as outside the linearization of Eq. (14)


def parameter_effects_figure(out: Path, config_path: str | Path, samples: int = 1601) -> FigureOutput:
    """Fig. 7: effect of zeta0 (a) and of the quadratic resistance delta0 (b) near omega ~ 1,
    multiple scales with (26). Writes ``fig7_parameter_effects.png`` and ``.csv`` (columns: panel,
    value, curve, segment, sigma, p_eff, mean_speed, twist_amplitude, stable)."""
    from .analysis.frequency_response import multiple_scales_curve
    from .models.linearized import linearize
    from .plotting import plot_response_families

    config = load_config(config_path)
    sigmas = np.linspace(-4.0, 4.0, samples)
    panels, columns, numbers = [], [], {}
    for panel, (key, values, name, symbol, unit) in enumerate([
            ("crankshaft.output_damping_ratio", FIG7_ZETA0, "zeta0", "ζ0", ""),
            ("load.resisting_torque.quadratic", FIG7_DELTA0, "delta0", "δ0", " N m s²")]):
        family = []
        for value in values:
            curve = multiple_scales_curve(linearize(config.with_overrides({key: value})), sigmas, "26")
            family.append((f"{symbol} = {value:g}{unit}", curve))
            columns.append({"panel": np.full(curve.sigma.size, float(panel)), "value": np.full(curve.sigma.size, value),
                            **curve.columns()})
            peak = curve.peak()
            numbers.update({f"{name}_{value:g}_peak_twist": peak["twist_amplitude"],
                            f"{name}_{value:g}_p_eff_at_peak_bar": peak["p_eff"] / 1e5,
                            f"{name}_{value:g}_unstable_points": float(np.sum(~curve.stable))})
        panels.append((f"({'ab'[panel]}) effect of {symbol} (multiple scales, Eq. 26)", family))
    fig, axes = _subplots(1, 2, figsize=(11, 4.4))
    plot_response_families(panels, ax=list(axes))
    for ax, (_, family) in zip(axes, panels):
        beyond = [label for label, curve in family if curve.peak()["twist_amplitude"] > FIG7_LINEAR_TWIST]
        if beyond:
            ax.text(0.98, 0.62, f"{', '.join(beyond)}: peak twist beyond {FIG7_LINEAR_TWIST:g} rad,\noutside the "
                    "linearization (read qualitatively)", transform=ax.transAxes, fontsize=7, va="top", ha="right")
    fig.suptitle(f"Fig. 7 on {config.name} (solid stable, dashed or dotted unstable)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    png = _save(fig, out / "fig7_parameter_effects.png")
    csv = write_csv(out / "fig7_parameter_effects.csv", {k: np.concatenate([c[k] for c in columns]) for k in columns[0]})
    return FigureOutput([png, csv], numbers)


def fig7(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 7 on the Fig. 4 config."""
    return parameter_effects_figure(out, _config_path("fig4_two_dof_eps005"), samples=401 if fast else 1601)


# ------------------------------------------------------------------------------------------
# Fig. 5: the Sommerfeld effect in time


FIG5_P_EFF = 1.4e5  # Pa (rho_hat = 0.395): three stable motions in both analyses (docs/validation.md)
FIG5_SIGMAS = np.arange(-14.0, 20.0001, 0.1)  # detunings searched for the motions at FIG5_P_EFF


def _branch_crossings(branch, p_eff: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean speeds [rad/s] where a branch in p_eff passes ``p_eff`` (linear between its points),
    and their stability (that of the nearer point)."""
    value = np.array([q["value"] for q in branch.points])
    speed = np.array([q["mean_speed"] for q in branch.points])
    stable = np.array([q["stable"] for q in branch.points], dtype=bool)
    k = np.flatnonzero((value[:-1] - p_eff) * (value[1:] - p_eff) <= 0.0)
    s = (p_eff - value[k]) / (value[k + 1] - value[k])
    return speed[k] + s * (speed[k + 1] - speed[k]), np.where(s < 0.5, stable[k], stable[k + 1])


def _fig5_runs(model, linear, p_eff: float, point, duration: float, window: float, dt: float, coarse_dt: float) -> dict:
    """The nonlinear and the reduced linearized model with (26) from the zero-order solution of the
    constant solution ``point``:
    ``{name: (run to duration - window at coarse_dt, the last window at dt, periodic state, twist output)}``."""
    from .analysis.linear_transient import STATE_NAMES, initial_state, simulate_linearized, steady_response
    from .analysis.multiple_scales import zero_order_solution
    from .solvers.periodic import steady_state
    from .solvers.simulate import simulate

    def march(run, x0, names):
        head = run(duration - window, x0, coarse_dt)
        return head, run(window, np.array([head.states[n][-1] for n in names]), dt)

    x, dx = zero_order_solution(linear, point, 0.0)
    nonlinear = march(lambda d, x0, h: simulate(model, d, x0=x0, dt=h, progress=False),
                      np.concatenate([x[:, 0], point.mean_speed + dx[:, 0]]), model.state_names)
    reduced = march(lambda d, x0, h: simulate_linearized(linear, p_eff, d, x0, dt=h),
                    initial_state(linear, point), STATE_NAMES)
    return {"nonlinear": (*nonlinear, steady_state(model, guess=nonlinear[1]), "twist_1_load"),
            "reduced": (*reduced, steady_response(linear, p_eff, point), "twist")}


def _fig5_row(linear, point, runs: dict) -> dict[str, float]:
    """Mean speeds [rad/s] and order-1, -2 twist amplitudes [rad] of one motion: multiple scales
    (``ms_``), the reduced linearized model's periodic response and the end of its run, the nonlinear
    steady state and the end of its run."""
    forced = linear.inertia_response(point.mean_speed)
    row = {"ms_sigma": point.sigma, "ms_mean_speed": point.mean_speed, "ms_twist_order1": point.twist_amplitude,
           "ms_twist_order2": float(abs(forced[0] - forced[1]))}
    for name, (_, tail, steady, twist) in runs.items():
        row.update({f"{name}_mean_speed": steady.mean_speed, f"{name}_end_mean_speed": tail.mean_speed,
                    f"{name}_twist_order1": steady.order_amplitude(twist, 1), f"{name}_twist_order2": steady.order_amplitude(twist, 2)})
    row["nonlinear_stable"] = float(runs["nonlinear"][2].stable)
    return row


FIG5_EQ14_TIMES = (0.3, 1.0)  # s: Eq. (14) is run to these times; its orders are taken at each end


def _fig5_eq14(linear, p_eff: float, point, dt: float) -> tuple[list, dict[str, float]]:
    """Eq. (14) at the speed of (26) from the zero-order solution of ``point``: the runs to each of
    :data:`FIG5_EQ14_TIMES` (continued) and their numbers: mean load speed and order-1, -2 twist
    over the last engine cycle of the second run, and ``growth`` [1/s], the log rate of the order-1
    (or, if larger, order-2) twist between the two ends (0 for a steady response)."""
    from .analysis.linear_transient import EQ14_STATE_NAMES, eq14_initial_state, simulate_eq14

    runs, x0, t0 = [], eq14_initial_state(linear, point), 0.0
    for t1 in FIG5_EQ14_TIMES:
        run = simulate_eq14(linear, p_eff, point.mean_speed, t1 - t0, x0, dt=dt)
        runs.append(run)
        x0, t0 = np.array([run.states[n][-1] for n in EQ14_STATE_NAMES]), t1
    amp = [max(r.order_amplitude("twist", 1), r.order_amplitude("twist", 2)) for r in runs]
    last = runs[-1]
    return runs, {"eq14_mean_speed": last.mean_speed, "eq14_twist_order1": last.order_amplitude("twist", 1),
                  "eq14_twist_order2": last.order_amplitude("twist", 2),
                  "eq14_growth": math.log(amp[1] / amp[0]) / (FIG5_EQ14_TIMES[1] - FIG5_EQ14_TIMES[0])}


def _running_mean_speed(history, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and mean speeds [rad/s] of the reference coordinate over the ``window`` [s]
    before each sample (angle difference over time difference: exact at the samples)."""
    angle, t = history.states[history.reference], history.t
    n = max(1, int(round(window / (t[1] - t[0]))))
    return t[n:], (angle[n:] - angle[:-n]) / (t[n:] - t[:-n])


FIG5_SPEED_WINDOW = 1.0  # s: the running mean of the load speed panels (about 40-200 engine cycles)
FIG5_RHO005_CONFIG = "fig5_two_dof_eps005_light_load"  # Fig. 4's shaft, M_R = 0.00136 N m s * w: the paper's rho_hat
FIG5_RHO005_P_RANGE = (0.10e5, 0.30e5)  # p_eff [Pa] of its branch: omega ~ 0.2-0.35, the superharmonics of orders 3-5


def response_histories_figure(out: Path, config_path: str | Path, p_eff: float = FIG5_P_EFF, *, duration: float = 60.0,
                              window: float = 0.05, dt: float = 1e-4, coarse_dt: float = 1e-2,
                              branch_points: int | None = 400) -> FigureOutput:
    """Fig. 5a-b: at one p_eff, the nonlinear model (a), Eq. (14) at the speed of (26) (b) and the
    reduced linearized model with (26), each from the zero-order solutions of the stable constant
    solutions of multiple scales with (26) (the paper's rho_hat = 0.05: :func:`rho005_figure`).

    Each nonlinear end state is polished into a periodic steady state (``steady_state``) and, with
    ``branch_points``, compared with the crossings of the branch of the Fig. 4 system over
    ``FIG5_P_RANGE``; the
    reduced model's periodic response is :func:`~enginedyn.analysis.linear_transient.steady_response`;
    Eq. (14) is :func:`_fig5_eq14`.
    Writes ``fig5.png`` (twist over the last ``window`` s; the load speed's running mean over
    :data:`FIG5_SPEED_WINDOW` against the periodic states), ``fig5.csv`` (the twist windows,
    ``dt``), ``fig5_speeds.csv`` (load speeds, ``coarse_dt``) and ``fig5_motions.csv`` (one row
    per motion: :func:`_fig5_row`).
    """
    from matplotlib.lines import Line2D

    from .analysis.multiple_scales import constant_solutions_at
    from .models import build_model
    from .models.linearized import linearize

    config = load_config(config_path, {P_EFF: p_eff})
    model, linear = build_model(config), linearize(config)
    solutions = constant_solutions_at(linear, p_eff, FIG5_SIGMAS)
    motions = [q for q in solutions if q.stable]
    numbers = {"p_eff_bar": p_eff / 1e5, "rho_hat": linear.rho_hat(p_eff), "ms_motions": float(len(solutions)),
               "ms_stable_motions": float(len(motions))}
    crossings = None
    if branch_points:
        crossings, stable = _branch_crossings(_two_dof_branch(str(config_path), FIG5_P_RANGE, branch_points), p_eff)
        for i, (speed, ok) in enumerate(zip(crossings, stable), 1):
            numbers.update({f"branch_crossing_{i}_mean_speed": float(speed), f"branch_crossing_{i}_stable": float(ok)})
    fig, axes = _subplots(2, 3, figsize=(16, 7.8))
    twists, speeds, rows = {}, {}, []
    for k, point in enumerate(motions, 1):
        runs = _fig5_runs(model, linear, p_eff, point, duration, window, dt, coarse_dt)
        row = _fig5_row(linear, point, runs)
        eq14_runs, eq14_numbers = _fig5_eq14(linear, p_eff, point, dt)
        row.update(eq14_numbers)
        if crossings is not None:
            row["branch_mean_speed"] = float(crossings[np.argmin(np.abs(crossings - row["nonlinear_mean_speed"]))])
        rows.append(row)
        numbers.update({f"{key}_{k}": float(value) for key, value in row.items()})
        periodic = runs["nonlinear"][2].mean_speed  # the reference of every speed panel
        color = f"C{k - 1}"
        for col, (name, (head, tail, steady, twist)) in zip((0, 2), runs.items()):
            t = head.t[-1] + tail.t
            twists["time_s"], speeds["time_s"] = t, head.t
            twists[f"twist_{name}_{k}"], speeds[f"speed_{name}_{k}"] = tail.outputs[twist], head.outputs["speed"]
            sigma = (steady.mean_speed / linear.omega0 - 1) / linear.epsilon
            axes[0, col].plot(t, tail.outputs[twist], color=color, lw=0.9,
                              label=f"{steady.mean_speed:.1f} rad/s (sigma {sigma:+.2f})")
            t_mean, mean = _running_mean_speed(head, FIG5_SPEED_WINDOW)
            axes[1, col].plot(t_mean, mean - periodic, color=color, lw=1.2, label=f"motion {k}: {periodic:.1f} rad/s")
            axes[1, col].axhline(point.mean_speed - periodic, color=color, ls="--", lw=1.0)
            if name == "reduced":
                axes[1, col].axhline(steady.mean_speed - periodic, color=color, ls="-.", lw=1.0)
        first, second = eq14_runs
        shown = first.t >= first.t[-1] - window
        growth = eq14_numbers["eq14_growth"]
        label = f"at {point.mean_speed:.1f} rad/s" + (f": grows, {growth:.1f}/s" if growth > 0.1 else "")
        axes[0, 1].plot(first.t[shown], first.outputs["twist"][shown], color=color, lw=0.9, label=label)
        if growth <= 0.1:  # a bounded response: its mean speed over one engine cycle
            for part, t0 in ((first, 0.0), (second, first.t[-1])):
                t_mean, mean = _running_mean_speed(part, 4 * math.pi / point.mean_speed)
                axes[1, 1].plot(t0 + t_mean, mean - periodic, color=color, lw=1.2,
                                label=f"motion {k}" if part is first else None)
            axes[1, 1].axhline(point.mean_speed - periodic, color=color, ls="--", lw=1.0)
    for col in range(3):
        ax = axes[1, col]
        ax.axhline(0.0, color="k", ls=":", lw=1.2)
        handles = [*ax.get_legend_handles_labels()[0]]
        handles += [Line2D([], [], color="k", ls=":", lw=1.2, label="0: periodic state of (a)"),
                    Line2D([], [], color="0.3", ls="--", lw=1.0, label="speed of (26), multiple scales")]
        if col == 2:
            handles.append(Line2D([], [], color="0.3", ls="-.", lw=1.0, label="periodic state of the reduced model"))
        ax.legend(handles=handles, fontsize=7, loc="lower right")
    axes[1, 1].set_ylim(axes[1, 0].get_ylim())
    titles = ("(a) nonlinear model (Eqs. 4, 5)", "(b) Eq. (14) at the speed of (26)",
              "reduced linearized model with (26)")
    for col, title in enumerate(titles):
        span = f"{1e3 * window:.0f} ms to {FIG5_EQ14_TIMES[0]:g} s" if col == 1 else f"last {1e3 * window:.0f} ms"
        axes[0, col].set_title(f"{title}: twist, {span}", fontsize=9)
        axes[0, col].set_ylabel("twist theta - psi [rad]")
        axes[0, col].legend(fontsize=7, title="mean speed" if col == 1 else "periodic state: mean speed",
                            title_fontsize=7)
        mean_over = "one engine cycle (motion 1 unbounded: not drawn)" if col == 1 else f"{FIG5_SPEED_WINDOW:g} s"
        axes[1, col].set_title(f"load speed, mean over {mean_over}", fontsize=9)
        axes[1, col].set_ylabel("mean load speed minus the periodic state of (a) [rad/s]", fontsize=8)
        for ax in axes[:2, col]:
            ax.set_xlabel("time [s]")
            ax.grid(alpha=0.3)
    fig.suptitle(f"Fig. 5 on {config.name}: p_eff = {p_eff / 1e5:g} bar (rho_hat = {linear.rho_hat(p_eff):.3f}), "
                 "from the zero-order solutions of multiple scales with (26)", fontsize=10)
    fig.tight_layout()
    table = {"motion": np.arange(1.0, len(rows) + 1), **{key: np.array([r[key] for r in rows]) for key in rows[0]}}
    files = [_save(fig, out / "fig5.png"), write_csv(out / "fig5.csv", twists), write_csv(out / "fig5_speeds.csv", speeds),
             write_csv(out / "fig5_motions.csv", table)]
    return FigureOutput(files, numbers)


def rho005_figure(out: Path, config_path: str | Path, fig4_config: str | Path, *, duration: float = 60.0,
                  window: float = 0.1, dt: float = 1e-4, coarse_dt: float = 1e-2,
                  branch_points: int | None = 800) -> FigureOutput:
    """Fig. 5 at the paper's rho_hat = 0.05 on the light-load config ``config_path``.

    (a) Its nonlinear branch against rho_hat (the paper's Fig. 4b axis, over
    :data:`FIG5_RHO005_P_RANGE`, at most ``branch_points``) with the crossings of 0.05; (b) the
    nonlinear model from rigid rotation at the speed of each stable crossing, ``duration`` [s] at
    ``coarse_dt`` then ``window`` at ``dt``: the running mean of its load speed minus its polished
    periodic state; (c) the twist over the last ``window`` s. Writes ``fig5_rho005.png`` and
    ``fig5_rho005.csv`` (the twists). Numbers ``rho005_*``, and ``no_load_trough_rho_hat``: on
    ``fig4_config`` with no load at all, the least rho_hat at which (26) has a motion between the
    omega ~ 1/2 and omega ~ 1 resonances.
    """
    from .analysis.multiple_scales import constant_solutions_at, frequency_response
    from .models import build_model
    from .models.linearized import linearize
    from .solvers.periodic import steady_state
    from .solvers.simulate import simulate

    light = load_config(config_path)
    linear = linearize(light)
    p_eff = 0.05 / linear.rho_hat(1.0)  # rho_hat is proportional to p_eff
    model = build_model(light.with_overrides({P_EFF: p_eff}))
    no_load = linearize(load_config(fig4_config, {"load.resisting_torque.constant": 0.0,
                                                  "load.resisting_torque.linear": 0.0}))
    between = frequency_response(no_load, np.arange(-9.0, -0.995, 0.01), "26")  # sigma: omega = 0.55 .. 0.95
    trough = min(between, key=lambda q: q.p_eff)
    numbers = {"rho005_p_eff_bar": p_eff / 1e5, "rho005_load_linear": light.load.resisting_torque.linear,
               "rho005_ms_motions": float(len(constant_solutions_at(linear, p_eff, FIG5_SIGMAS))),
               "no_load_trough_rho_hat": float(no_load.rho_hat(trough.p_eff)),
               "no_load_trough_mean_speed": float(trough.mean_speed)}
    fig, axes = _subplots(1, 3, figsize=(16, 4.6))
    ax_b, ax_s, ax_t = axes
    twists = {}
    starts = []
    if branch_points:
        branch = _two_dof_branch(str(config_path), FIG5_RHO005_P_RANGE, branch_points)
        cols = branch.columns()
        _styled(ax_b, linear.rho_hat(cols["value"]), cols["mean_speed"], cols["stable"], "k")
        crossings, stable = _branch_crossings(branch, p_eff)
        for i, (speed, ok) in enumerate(zip(crossings, stable), 1):
            numbers.update({f"rho005_crossing_{i}_mean_speed": float(speed), f"rho005_crossing_{i}_stable": float(ok)})
            ax_b.plot(0.05, speed, "o" if ok else "x", color="C3", ms=6, mfc="none")
        starts = [float(w) for w, ok in zip(crossings, stable) if ok]
        ax_b.axvline(0.05, color="C3", ls=":", lw=1.0)
    ax_b.set_xlabel("rho_hat (our normalization, docs/linear_analysis.md section 10)")
    ax_b.set_ylabel("mean load speed [rad/s]")
    ax_b.set_title(f"(a) rho_hat = 0.05 ({p_eff / 1e5:.3f} bar), M_R = {light.load.resisting_torque.linear:g} N m s * w: "
                   "branch (solid stable), o/x crossings", fontsize=8)
    for k, w0 in enumerate(starts, 1):
        head = simulate(model, duration - window, initial_speed=w0, dt=coarse_dt, progress=False)
        tail = simulate(model, window, x0=np.array([head.states[n][-1] for n in model.state_names]), dt=dt, progress=False)
        steady = steady_state(model, guess=tail)
        numbers.update({f"rho005_nonlinear_mean_speed_{k}": steady.mean_speed, f"rho005_end_mean_speed_{k}": tail.mean_speed,
                        f"rho005_nonlinear_stable_{k}": float(steady.stable),
                        f"rho005_twist_max_{k}": float(np.max(np.abs(tail.outputs["twist_1_load"])))})
        color = f"C{k - 1}"
        t_mean, mean = _running_mean_speed(head, FIG5_SPEED_WINDOW)
        ax_s.plot(t_mean, mean - steady.mean_speed, color=color, lw=1.2,
                  label=f"from {w0:.1f} rad/s: periodic state {steady.mean_speed:.2f} rad/s")
        ax_t.plot(head.t[-1] + tail.t, tail.outputs["twist_1_load"], color=color, lw=0.9, label=f"{steady.mean_speed:.1f} rad/s")
        twists["time_s"], twists[f"twist_{k}"] = head.t[-1] + tail.t, tail.outputs["twist_1_load"]
    ax_s.axhline(0.0, color="k", ls=":", lw=1.2, label="0: its periodic state")
    ax_s.set_title(f"(b) nonlinear model at rho_hat = 0.05 from rigid rotation: mean over {FIG5_SPEED_WINDOW:g} s", fontsize=9)
    ax_s.set_ylabel("mean load speed minus periodic state [rad/s]", fontsize=8)
    ax_t.set_title(f"(c) twist, last {1e3 * window:.0f} ms", fontsize=9)
    ax_t.set_ylabel("twist theta - psi [rad]")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in (ax_s, ax_t):
        ax.set_xlabel("time [s]")
    fig.suptitle(f"Fig. 5 at the paper's rho_hat = 0.05: {light.name} (M_R = {light.load.resisting_torque.linear:g} N m s * w)",
                 fontsize=10)
    fig.tight_layout()
    files = [_save(fig, out / "fig5_rho005.png"), write_csv(out / "fig5_rho005.csv", twists or {"time_s": np.zeros(0)})]
    return FigureOutput(files, numbers)


def fig5(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 5a-b on the Fig. 4 config at 1.4 bar: 60 s runs (fast: 0.3 s, no branch check)."""
    config = _config_path("fig4_two_dof_eps005")
    if fast:
        return response_histories_figure(out, config, duration=0.3, coarse_dt=1e-3, branch_points=None)
    return response_histories_figure(out, config)


def fig5_rho005(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 5 at the paper's rho_hat = 0.05 on the light-load config: 60 s runs (fast: no branch, so no runs)."""
    light, fig4_config = _config_path(FIG5_RHO005_CONFIG), _config_path("fig4_two_dof_eps005")
    return rho005_figure(out, light, fig4_config, branch_points=None if fast else 800)


FIG5_JUMP_ZETA0 = 0.07  # zeta0 of the soft coupling in the jump figure: one S-curve, folds 0.3 bar apart
FIG5_JUMP_RANGE = (5.35e5, 6.05e5)  # Pa: the ramps run between these p_eff, across both folds (5.55, 5.86 bar)
FIG5_JUMP_RAMP_S = 1400.0  # s per ramp: 0.0005 bar/s, the lag tau dp/dt ~ 0.0125 bar with tau = I_L/gamma0 ~ 25 s
FIG5_JUMP_HOLD_S = 300.0  # s at the end value after each ramp (twelve time constants)


def _cycle_means(history) -> tuple[np.ndarray, np.ndarray]:
    """Mid times [s] and mean load speeds [rad/s] of the whole 720 deg cycles of a history
    (cycle starts interpolated in the load angle)."""
    angle = history.states[history.reference]
    starts = np.interp(np.arange(angle[0] + 4 * math.pi, angle[-1], 4 * math.pi), angle, history.t)
    return 0.5 * (starts[1:] + starts[:-1]), 4 * math.pi / np.diff(starts)


def _stable_speed(cols: dict, p_eff: float, near: float) -> float:
    """Mean speed [rad/s] of the stable part of a branch (columns) at ``p_eff`` nearest ``near``
    (linear between its points); nan if none crosses."""
    value, speed, stable = cols["value"], cols["mean_speed"], cols["stable"].astype(bool)
    k = np.flatnonzero((value[:-1] - p_eff) * (value[1:] - p_eff) <= 0.0)
    k = k[stable[k] & stable[k + 1]]
    if not k.size:
        return math.nan
    w = speed[k] + (p_eff - value[k]) / (value[k + 1] - value[k]) * (speed[k + 1] - speed[k])
    return float(w[np.argmin(np.abs(w - near))])


def _jump(speed: np.ndarray, window: int = 51) -> int:
    """Index of the steepest change of the cycle means ``speed`` along a ramp (the jump), in
    their moving mean over ``window`` cycles (about 1 s; fewer on a short run)."""
    n = max(1, min(window, speed.size // 3))
    smooth = np.convolve(speed, np.ones(n) / n, mode="valid")
    return int(np.argmax(np.abs(np.gradient(smooth)))) + n // 2


def sommerfeld_figure(out: Path, *, ramp_s: float = FIG5_JUMP_RAMP_S, hold_s: float = FIG5_JUMP_HOLD_S,
                      intervals: int | None = None, max_points: int = 400, rtol: float = 1e-8) -> FigureOutput:
    """The Sommerfeld jump in time: the single cylinder on its soft coupling (zeta0 =
    :data:`FIG5_JUMP_ZETA0`), p_eff ramped slowly up across :data:`FIG5_JUMP_RANGE` from the lower
    branch and back down from where the up ramp ended, drawn over the branch of steady states.

    Parameters
    ----------
    out
        Output directory: ``fig5_sommerfeld_jump.png``, ``fig5_sommerfeld_jump.csv`` (cycle means of
        both ramps, thinned to every 10th cycle: ramp, time_s, p_eff, mean_speed) and
        ``fig5_sommerfeld_branch.csv`` (the branch, :meth:`Branch.columns`).
    ramp_s, hold_s
        Duration of each ramp [s] and of the hold at its end value after it [s].
    intervals
        Collocation intervals of the branch (default: the config's).
    max_points
        At most this many branch points (8 to 4.8 bar).
    rtol
        Relative tolerance of CVODES.
    """
    from .models import build_model
    from .solvers.continuation import continuation
    from .solvers.periodic import steady_state
    from .solvers.schedule import ParameterRamp
    from .solvers.simulate import simulate

    overrides = {"crankshaft.output_damping_ratio": FIG5_JUMP_ZETA0, P_EFF: 8e5,
                 **({"solver.intervals": intervals} if intervals else {})}
    config = load_config(_config_path("single_cylinder_soft_coupling"), overrides)
    model = build_model(config)
    branch = continuation(model, P_EFF, 8e5, 4.8e5, max_points=max_points, progress=False)
    cols = branch.columns()
    folds = sorted((sp for sp in branch.special_points if sp.type == "fold"), key=lambda sp: sp.value)
    low, high = FIG5_JUMP_RANGE
    start = steady_state(model, parameters={P_EFF: low})  # the cold start lands on the lower branch
    y0 = start.orbit_y[0]  # (theta_1 - psi, omega_1, omega_L) at psi = 0
    x = np.array([y0[0], 0.0, y0[1], y0[2]])
    runs, numbers = {}, {"zeta0": FIG5_JUMP_ZETA0, "ramp_rate_bar_per_s": (high - low) / 1e5 / ramp_s,
                         "start_mean_speed": start.mean_speed}
    for name, (a, b) in (("up", (low, high)), ("down", (high, low))):
        ramp = ParameterRamp(P_EFF, a, b, ramp_s)
        history = simulate(model, ramp_s + hold_s, x0=x, ramp=ramp, dt=5e-3, rtol=rtol, atol=1e-6, progress=False)
        x = np.array([history.states[n][-1] for n in model.state_names])
        t, speed = _cycle_means(history)
        runs[name] = (t, ramp.value(t), speed)
        k = _jump(speed)
        numbers.update({f"{name}_jump_p_eff_bar": float(ramp.value(t[k]) / 1e5), f"{name}_jump_time_s": float(t[k]),
                        f"{name}_end_mean_speed": history.mean_speed,
                        f"{name}_end_branch_mean_speed": _stable_speed(cols, b, history.mean_speed)})
    for sp, tag in zip(folds, ("lower", "upper")):
        numbers.update({f"fold_{tag}_p_eff_bar": sp.value / 1e5, f"fold_{tag}_mean_speed": sp.mean_speed})
    # quasi-steady: the ramps against the stable branch at p_eff away from the folds
    for name, p_check in (("up", 5.45e5), ("down", 5.95e5)):
        t, p_ramp, speed = runs[name]
        inside = t < ramp_s
        k = int(np.argmin(np.abs(np.where(inside, p_ramp, np.inf) - p_check)))
        numbers[f"{name}_minus_branch_at_{p_check / 1e5:g}bar"] = float(speed[k] - _stable_speed(cols, p_check, speed[k]))

    numbers = {key: value for key, value in numbers.items() if math.isfinite(value)}  # no branch there (fast mode)
    fig, (ax, ax_t) = _subplots(1, 2, figsize=(12.5, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    p_bar = cols["value"] / 1e5
    stable = cols["stable"].astype(bool)
    ax.plot(p_bar, np.where(stable, cols["mean_speed"], np.nan), "k-", lw=2.2, label="steady states, stable")
    ax.plot(p_bar, np.where(stable, np.nan, cols["mean_speed"]), "k--", lw=1.2, label="steady states, unstable")
    for sp in folds:
        ax.plot(sp.value / 1e5, sp.mean_speed, "o", color="C3", ms=7, mfc="none", mew=1.5)
        ax.annotate(f"fold {sp.value / 1e5:.3f} bar", (sp.value / 1e5, sp.mean_speed), textcoords="offset points",
                    xytext=(6, -12 if sp is folds[-1] else 6), fontsize=7, color="C3")
    for name, color in (("up", "C0"), ("down", "C1")):
        t, p_ramp, speed = runs[name]
        label = f"ramp {name}: jump at {numbers[f'{name}_jump_p_eff_bar']:.3f} bar"
        ax.plot(p_ramp / 1e5, speed, color=color, lw=1.0, label=label)
        k = _jump(speed)
        j = min(k + 20, speed.size - 1)
        ax.annotate("", xy=(p_ramp[j] / 1e5, speed[j]), xytext=(p_ramp[k] / 1e5, speed[k]),
                    arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5})
        ax_t.plot(t, speed, color=color, lw=1.0, label=f"ramp {name}")
    ax.set_xlim(low / 1e5 - 0.05, high / 1e5 + 0.05)
    ax.set_xlabel("p_eff [bar]")
    ax.set_ylabel("mean load speed over each cycle [rad/s]")
    ax.set_title(f"(a) ramps of {numbers['ramp_rate_bar_per_s']:g} bar/s over the branch (o: folds)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    twin = ax_t.twinx()
    for name, color in (("up", "C0"), ("down", "C1")):
        t, p_ramp, _ = runs[name]
        twin.plot(t, p_ramp / 1e5, color=color, ls=":", lw=1.0)
    twin.set_ylabel("p_eff [bar] (dotted)")
    ax_t.set_xlabel("time from the start of the ramp [s]")
    ax_t.set_ylabel("mean load speed [rad/s]")
    ax_t.set_title(f"(b) in time: {ramp_s:g} s ramp, then {hold_s:g} s at the end value", fontsize=9)
    ax_t.legend(fontsize=7, loc="upper left")
    ax_t.grid(alpha=0.3)
    fig.suptitle(f"Sommerfeld jump: single cylinder, soft coupling (k0 = 500 N m/rad, zeta0 = {FIG5_JUMP_ZETA0:g}), "
                 "p_eff ramped up and down", fontsize=10)
    fig.tight_layout()
    png = _save(fig, out / "fig5_sommerfeld_jump.png")
    every = slice(None, None, 10)
    table = {key: np.concatenate([col[every] for col in columns]) for key, columns in (
        ("ramp", [np.full(runs[n][0].size, float(i)) for i, n in enumerate(runs)]),
        ("time_s", [runs[n][0] for n in runs]), ("p_eff", [runs[n][1] for n in runs]),
        ("mean_speed", [runs[n][2] for n in runs]))}
    files = [png, write_csv(out / "fig5_sommerfeld_jump.csv", table), write_csv(out / "fig5_sommerfeld_branch.csv", cols)]
    return FigureOutput(files, numbers)


def fig5_soft_coupling(out: Path, fast: bool = False) -> FigureOutput:
    """The Sommerfeld jump on the soft coupling: 1400 s ramps of p_eff up and down (0.0005 bar/s),
    each held 300 s at its end value (fast: 2 s ramps on a 32-interval branch of 6 points, so
    there is no jump)."""
    if fast:
        return sommerfeld_figure(out, ramp_s=2.0, hold_s=0.5, intervals=32, max_points=6, rtol=1e-6)
    return sommerfeld_figure(out)


# ------------------------------------------------------------------------------------------
# The Sommerfeld region in two parameters (docs/continuation.md, "The Sommerfeld region in two parameters")


REGION_ZETA0 = 0.07  # zeta0 of the branch the fold curves start from: one S-curve, folds at 5.55 and 5.86 bar
REGION_BRANCH = (6.2e5, 5.3e5)  # Pa: its p_eff range, across both folds
REGION_PANELS = {  # panel: (second parameter, symbol, unit, range, range in the fast mode)
    "a": ("crankshaft.output_stiffness", "k_0", "N m/rad", (350.0, 1650.0), (490.0, 510.0)),
    "b": ("crankshaft.output_damping_ratio", r"\zeta_0", "", (0.045, 0.13), (0.068, 0.072)),
}
REGION_SWEEPS = 20  # brute force: one-parameter sweeps in p_eff at this many values of the second parameter
REGION_MARGIN = 0.1e5  # Pa: each sweep runs this far beyond the fold curves' p_eff at its value


def _fold_runs(model, branch, key: str, lo: float, hi: float, fast: bool) -> list:
    """The fold curves of both folds of ``branch`` in ``key`` over [lo, hi], up and down from the
    branch's value (``fast``: only down to ``lo``, in steps of up to 0.5): a list of
    :class:`FoldCurve`. A run that comes back to its start2 has passed a cusp and followed the
    other fold over the whole range, so that fold is not run again."""
    from .solvers.fold_curve import continue_special_point

    folds = [k + 1 for k, sp in enumerate(branch.special_points) if sp.type == "fold"]
    steps = {"ds": 0.25, "ds_max": 0.5, "max_points": 4} if fast else {"max_points": 400}
    runs = []
    for point in folds:
        if any(run.end == "returned to start2" for run in runs):
            break
        for start2, stop2 in ((hi, lo),) if fast else ((lo, hi), (hi, lo)):
            runs.append(continue_special_point(model, branch, point, key, start2, stop2, progress=False,
                                               on_failure="warn", **steps))
    return runs


def _fold_sides(runs) -> tuple[list[tuple[np.ndarray, ...]], list]:
    """The runs split at their cusps into pieces without a turn of the second parameter, each
    (p_eff, value2, stable, quadratic coefficient) in curve order, and the cusps."""
    pieces, cusps = [], []
    for run in runs:
        cols = run.columns()
        value, value2, stable, quadratic = (cols[k] for k in ("value", "value2", "stable", "quadratic_coefficient"))
        turns = [sp for sp in run.special_points if sp.type == "cusp"]
        cusps += turns
        span, span2 = max(np.ptp(value), 1e-300), max(np.ptp(value2), 1e-300)
        cut = [0, *(int(np.argmin(np.hypot((value - sp.value) / span, (value2 - sp.value2) / span2))) for sp in turns),
               value.size - 1]
        for a, b in itertools.pairwise(cut):  # the pieces share the point nearest the cusp
            if b > a:
                pieces.append((value[a:b + 1], value2[a:b + 1], stable[a:b + 1].astype(bool), quadratic[a:b + 1]))
    return pieces, cusps


def _curve_p_eff(pieces, value2: float) -> np.ndarray:
    """p_eff [Pa] of the fold curve pieces at ``value2``: a cubic through the four points of a
    piece nearest it (exact at its points)."""
    found = []
    for value, v2, *_ in pieces:
        k = np.flatnonzero((v2[:-1] - value2) * (v2[1:] - value2) <= 0.0)
        for i in k:
            near = slice(max(0, min(i - 1, v2.size - 4)), max(0, min(i - 1, v2.size - 4)) + 4)
            x, y = v2[near], value[near]
            scale = max(np.ptp(x), 1e-300)
            found.append(np.polyval(np.polyfit((x - x[0]) / scale, y, min(3, x.size - 1)), (value2 - x[0]) / scale))
    return np.unique(np.round(np.array(found, dtype=float), 6))


def _stable_count(branch, p_eff: float) -> tuple[int, int]:
    """Stable and unstable steady states of a branch in p_eff at ``p_eff``."""
    _, stable = _branch_crossings(branch, p_eff)
    return int(np.sum(stable)), int(np.sum(~stable))


def _region_table(rows: list[tuple], names: Sequence[str]) -> dict[str, np.ndarray]:
    """CSV columns of rows (panel letter, numbers...): the panel as 0, 1, ... (a, b, ...)."""
    return {name: np.array([float(row[i]) if i else float(ord(row[0]) - ord("a")) for row in rows])
            for i, name in enumerate(names)}


def sommerfeld_region_figure(out: Path, fast: bool = False) -> FigureOutput:
    """The Sommerfeld region of the soft coupling (``single_cylinder_soft_coupling``, zeta0 =
    :data:`REGION_ZETA0`) in (p_eff, k0) and (p_eff, zeta0): the fold curves bounding it
    (:func:`~enginedyn.continue_special_point` from the folds of one p_eff branch), cusps marked,
    the region shaded, and the folds of one-parameter sweeps at :data:`REGION_SWEEPS` values of the
    second parameter (brute force) over them.

    Parameters
    ----------
    out
        Output directory: ``sommerfeld_region.png``, ``sommerfeld_region_curves.csv`` (panel,
        piece, p_eff [Pa], value2, stable) and ``sommerfeld_region_sweeps.csv`` (panel, value2,
        fold p_eff [Pa], the fold curve's p_eff [Pa] there (NaN for a fold of another fold pair),
        the stable and unstable states midway between the sweep's first two folds).
    fast
        The ranges of :data:`REGION_PANELS`'s fast column (no cusp), the curves only down to its
        lower end in steps of up to 0.5, and one sweep per panel, at that end (where the curves
        end exactly).
    """
    from .models import build_model
    from .solvers.continuation import continuation

    config = _config("single_cylinder_soft_coupling", {"crankshaft.output_damping_ratio": REGION_ZETA0}, fast=True)
    model = build_model(config)
    branch = continuation(model, P_EFF, *REGION_BRANCH, progress=False)
    fig, axes = _subplots(1, len(REGION_PANELS), figsize=(6.0 * len(REGION_PANELS), 5.0))
    numbers, curve_rows, sweep_rows = {}, [], []
    for (panel, (key, symbol, unit, full, short)), ax in zip(REGION_PANELS.items(), np.atleast_1d(axes)):
        lo, hi = short if fast else full
        runs = _fold_runs(model, branch, key, lo, hi, fast)
        pieces, cusps = _fold_sides(runs)
        for n, (value, value2, stable, _) in enumerate(pieces):
            curve_rows += [(panel, n, v, v2, float(s)) for v, v2, s in zip(value, value2, stable)]
            _styled(ax, value / 1e5, value2, stable, "k", label="fold curves (dashed: fold orbit unstable)" if n == 0
                    else None, lw=1.6)
        # the region: the fold of the upper strand (quadratic coefficient > 0) up in value2, the other back
        sides = [np.concatenate([np.column_stack(q[:2]) for q in pieces if (np.median(q[3]) > 0) == upper] or
                                [np.empty((0, 2))]) for upper in (True, False)]
        outline = np.concatenate([sides[0][np.argsort(sides[0][:, 1])], sides[1][np.argsort(-sides[1][:, 1])]])
        values2 = np.array([lo]) if fast else np.linspace(lo, hi, REGION_SWEEPS)
        distances, bistable, others, others_shown = [], 0, 0, False
        for value2 in values2:
            on_curve = _curve_p_eff(pieces, value2)
            around = on_curve if on_curve.size else np.array([c.value for c in cusps] or [np.mean(REGION_BRANCH)])
            margin = REGION_MARGIN / (3 if fast else 1)
            sweep = continuation(model, P_EFF, float(around.max() + margin), float(around.min() - margin),
                                 parameters={key: float(value2)}, progress=False, max_points=400, on_failure="warn")
            folds = np.array(sorted(sp.value for sp in sweep.special_points if sp.type == "fold"))
            stable_mid, unstable_mid = _stable_count(sweep, float(folds[:2].mean())) if folds.size >= 2 else (0, 0)
            bistable += stable_mid >= 2
            # each curve's p_eff against the sweep's nearest fold; the others belong to fold pairs not traced here
            nearest = {int(np.argmin(np.abs(folds - c))): c for c in on_curve} if folds.size else {}
            distances += [abs(folds[k] / c - 1.0) for k, c in nearest.items()]
            others += folds.size - len(nearest)
            for k, fold in enumerate(folds):
                sweep_rows.append((panel, value2, fold, nearest.get(k, math.nan), float(stable_mid), float(unstable_mid)))
            if folds.size >= 2:
                ax.plot([folds.min() / 1e5, folds.max() / 1e5], [value2, value2], "-", lw=0.8, alpha=0.8,
                        color="C2" if stable_mid >= 2 else "C3")
            first = value2 == values2[0]
            ax.plot(folds[list(nearest)] / 1e5, np.full(len(nearest), value2), "o", color="C0", ms=5, mfc="none",
                    mew=1.0, label="folds of p_eff sweeps (brute force)" if first else None)
            rest = np.delete(folds, list(nearest))
            ax.plot(rest / 1e5, np.full(rest.size, value2), "x", color="0.4", ms=4, mew=0.8,
                    label="their folds off the traced curves" if rest.size and not others_shown else None)
            others_shown = others_shown or bool(rest.size)
        ax.fill(outline[:, 0] / 1e5, outline[:, 1], color="C2", alpha=0.18, lw=0,
                label="two stable steady states and an unstable one (sweeps: green lines)")
        for sp in cusps:
            ax.plot(sp.value / 1e5, sp.value2, "*", color="C3", ms=12, label=f"cusp {sp.value / 1e5:.4f} bar, "
                    f"${symbol}$ = {sp.value2:.5g}")
            numbers.update({f"{panel}_cusp_p_eff_bar": sp.value / 1e5, f"{panel}_cusp_value2": sp.value2,
                            f"{panel}_cusp_mean_speed": sp.mean_speed})
        numbers.update({f"{panel}_fold_curve_points": float(sum(len(r.points) for r in runs)),
                        f"{panel}_fold_curve_min_p_eff_bar": float(outline[:, 0].min() / 1e5),
                        f"{panel}_fold_curve_max_p_eff_bar": float(outline[:, 0].max() / 1e5),
                        f"{panel}_sweeps": float(values2.size),
                        f"{panel}_sweep_folds_on_the_curves": float(len(distances)),
                        f"{panel}_sweep_folds_of_other_pairs": float(others),
                        f"{panel}_sweeps_bistable": float(bistable),
                        f"{panel}_max_relative_distance_sweep_fold_to_curve": float(max(distances, default=math.nan))})
        unit_text = f" [{unit}]" if unit else ""
        ax.set_xlabel(r"$p_{eff}$ [bar]")
        ax.set_ylabel(f"${symbol}${unit_text}")
        ax.set_ylim(lo - 0.03 * (hi - lo), hi + 0.03 * (hi - lo))  # the sweeps at the ends inside
        ax.set_title(f"({panel}) in $p_{{eff}}$ and ${symbol}$: largest distance of a sweep's fold from the curves "
                     f"{numbers[f'{panel}_max_relative_distance_sweep_fold_to_curve']:.1e} (relative)", fontsize=8)
        ax.grid(alpha=0.3)
        _legend_below(ax, ncol=1)
    fig.suptitle(rf"Sommerfeld region: single cylinder, soft coupling ($k_0$ = 500 N m/rad, $\zeta_0$ = "
                 rf"{REGION_ZETA0:g} where not varied), where several steady states coexist", fontsize=10)
    fig.tight_layout()
    files = [_save(fig, out / "sommerfeld_region.png"),
             write_csv(out / "sommerfeld_region_curves.csv",
                       _region_table(curve_rows, ("panel", "piece", "p_eff", "value2", "stable"))),
             write_csv(out / "sommerfeld_region_sweeps.csv",
                       _region_table(sweep_rows, ("panel", "value2", "fold_p_eff", "curve_p_eff", "stable_between",
                                                  "unstable_between")))]
    return FigureOutput(files, numbers)


# ------------------------------------------------------------------------------------------
# Fig. 8: rigid engine, exact vs constant inertia, loaded vs idle


def fig8a(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 8a: mean speed vs p_eff (rigid engine) for exact and constant inertia, by continuation
    from 10 bar down to the minimum p_eff of the energy balance, with energy-balance (Eq. 19) dots.
    """
    from .models import build_model
    from .solvers.continuation import continuation
    from .solvers.periodic import NoSteadyState, energy_balance_speed, steady_state

    models = {kind: build_model(_config("four_cylinder_rigid", {"inertia": kind}, fast)) for kind in ("exact", "constant")}
    exact = models["exact"]
    try:  # at p_eff = 0 the balance always fails, and names the p_eff it needs
        energy_balance_speed(exact, parameters={P_EFF: 0.0})
    except NoSteadyState as exc:
        p_min = exc.minimum_p_eff
    dots = np.linspace(1.5e5, 10e5, 4 if fast else 10)
    fig, ax = _subplots(figsize=(6.5, 4.2))
    files, numbers, columns = [], {"minimum_p_eff_energy_balance_bar": p_min / 1e5}, {}
    for (kind, model), style in zip(models.items(), ("k-", "C3--")):
        branch = continuation(model, P_EFF, 10e5, p_min, max_points=12 if fast else 300, progress=False)
        cols = branch.columns()
        ax.plot(cols["value"] / 1e5, cols["mean_speed"], style, lw=1.3, label=f"{kind} inertia (continuation)")
        files.append(write_csv(out / f"fig8a_{kind}.csv", cols))
        numbers[f"{kind}_branch_lowest_p_eff_bar"] = float(cols["value"][-1] / 1e5)
        numbers[f"{kind}_branch_stalls"] = float(branch.end == "stall")
        columns[f"mean_speed_{kind}"] = np.array([steady_state(model, parameters={P_EFF: p}).mean_speed for p in dots])
    columns["mean_speed_energy_balance"] = np.array([energy_balance_speed(exact, parameters={P_EFF: p}) for p in dots])
    ax.plot(dots / 1e5, columns["mean_speed_energy_balance"], "o", color="C0", ms=5, label="energy balance, Eq. (19)")
    ax.axvline(p_min / 1e5, color="0.5", ls=":", lw=0.8)
    ax.text(p_min / 1e5, ax.get_ylim()[1] * 0.95, f" minimum p_eff {p_min / 1e5:.3f} bar", fontsize=7, va="top")
    ax.set_xlabel("p_eff [bar]")
    ax.set_ylabel("mean speed [rad/s]")
    ax.set_title("Fig. 8a: rigid engine, road vehicle, gear ratio 1.29", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    files.insert(0, _save(fig, out / "fig8a.png"))
    files.append(write_csv(out / "fig8a_points.csv", {"p_eff": dots, **columns}))
    speed_exact = columns["mean_speed_exact"]
    numbers["max_relative_difference_exact_constant"] = float(np.max(np.abs(columns["mean_speed_constant"] / speed_exact - 1)))
    numbers["max_relative_difference_energy_balance_exact"] = float(
        np.max(np.abs(columns["mean_speed_energy_balance"] / speed_exact - 1)))
    return FigureOutput(files, numbers)


FIG8_CASES = {  # name: (config, inertia)
    "loaded_exact": ("four_cylinder_rigid", "exact"),
    "loaded_constant": ("four_cylinder_rigid", "constant"),
    "idle_exact": ("four_cylinder_rigid_idle", "exact"),
    "idle_constant": ("four_cylinder_rigid_idle", "constant"),
}


@lru_cache(maxsize=2)
def _fig8_orbits(fast: bool) -> dict:
    """Steady states of Figs. 8b-d: the loaded engine at its 8 bar, the idling one at its 1 bar."""
    from .solvers.periodic import steady_state

    return {name: steady_state(_config(config, {"inertia": inertia}, fast)) for name, (config, inertia) in FIG8_CASES.items()}


def _fig8_histories(out: Path, fast: bool, panel: str, output: str, cases: dict[str, str], ylabel: str,
                    title: str) -> FigureOutput:
    """One panel of Figs. 8b-d: ``output`` vs the crank angle for ``cases`` {name: label}, the
    first as a thick black line, the second dashed red."""
    orbits = {name: _fig8_orbits(fast)[name] for name in cases}
    cols = _waveform_columns(orbits, [output])
    fig, ax = _subplots(figsize=(7, 4.2))
    numbers = {}
    for (name, label), style, lw in zip(cases.items(), ("k-", "C3--"), (2.0, 1.2)):
        ax.plot(cols["crank_angle_deg"], cols[f"{output}_{name}"], style, lw=lw, label=label)
        wf = orbits[name].waveforms[output]
        numbers[f"{name}_mean_speed"] = orbits[name].mean_speed
        numbers[f"{name}_{output}_peak_to_peak"] = float(np.max(wf) - np.min(wf))
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    _angle_axis(ax)
    files = [_save(fig, out / f"fig8{panel}.png"), write_csv(out / f"fig8{panel}.csv", cols)]
    return FigureOutput(files, numbers)


def fig8b(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 8b: angular acceleration over a cycle, idle (1 bar, thick) vs loaded (8 bar), exact inertia."""
    return _fig8_histories(out, fast, "b", "acceleration",
                           {"idle_exact": "idle (no vehicle, 1 bar)", "loaded_exact": "loaded (vehicle, 8 bar)"},
                           "acceleration [rad/s^2]", "Fig. 8b: crank acceleration, exact inertia")


def fig8c(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 8c: speed of the loaded engine (8 bar) over a cycle, exact vs constant inertia."""
    return _fig8_histories(out, fast, "c", "speed",
                           {"loaded_exact": "exact inertia I_E(theta)", "loaded_constant": "constant inertia I0"},
                           "speed [rad/s]", "Fig. 8c: loaded engine (vehicle, 8 bar)")


def fig8d(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 8d: speed of the idling engine (1 bar) over a cycle, exact vs constant inertia."""
    return _fig8_histories(out, fast, "d", "speed",
                           {"idle_exact": "exact inertia I_E(theta)", "idle_constant": "constant inertia I0"},
                           "speed [rad/s]", "Fig. 8d: idling engine (no vehicle, 1 bar)")


FIG8E_P_EFF = (1.0e5, 2.0e5, 4.0e5, 6.0e5, 8.0e5, 10.0e5)  # Pa: the p_eff of the inertia comparison, both systems


def fig8e(out: Path, fast: bool = False) -> FigureOutput:
    """Figs. 8c, d separated: the speed fluctuation (max - min over the cycle) for exact and constant
    inertia against p_eff, loaded (vehicle) and idle (no vehicle) at the same p_eff, so that the
    effects of p_eff and of the load are apart. Numbers per system and p_eff:
    ``{system}_{bar}bar_{mean_speed, fluctuation_exact, fluctuation_constant}``."""
    from .solvers.periodic import steady_state

    grid = FIG8E_P_EFF[::2] if fast else FIG8E_P_EFF
    systems = {"loaded": "four_cylinder_rigid", "idle": "four_cylinder_rigid_idle"}
    fig, axes = _subplots(1, 2, figsize=(11, 4.2))
    numbers, cols = {}, {"p_eff_bar": np.array(grid) / 1e5}
    for (system, config), color in zip(systems.items(), ("k", "C3")):
        rows = []
        for p in grid:
            orbits = {kind: steady_state(_config(config, {"inertia": kind, P_EFF: p}, fast)) for kind in ("exact", "constant")}
            pp = {kind: float(np.ptp(o.waveforms["speed"])) for kind, o in orbits.items()}
            rows.append((orbits["exact"].mean_speed, pp["exact"], pp["constant"]))
            tag = f"{system}_{p / 1e5:g}bar"
            numbers.update({f"{tag}_mean_speed": orbits["exact"].mean_speed, f"{tag}_fluctuation_exact": pp["exact"],
                            f"{tag}_fluctuation_constant": pp["constant"]})
        speed, exact, constant = (np.array(c) for c in zip(*rows))
        cols.update({f"{system}_mean_speed": speed, f"{system}_fluctuation_exact": exact,
                     f"{system}_fluctuation_constant": constant})
        axes[0].plot(cols["p_eff_bar"], exact, "-o", color=color, ms=4, label=f"{system}, exact inertia")
        axes[0].plot(cols["p_eff_bar"], constant, "--s", color=color, ms=4, mfc="none", label=f"{system}, constant inertia")
        axes[1].plot(cols["p_eff_bar"], exact / constant, "-o", color=color, ms=4, label=system)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("speed max - min over the cycle [rad/s]")
    axes[0].set_title("(a) speed fluctuation", fontsize=9)
    axes[1].axhline(1.0, color="0.5", lw=0.8)
    axes[1].set_yscale("log")
    axes[1].set_ylabel("fluctuation, exact over constant inertia")
    axes[1].set_title("(b) the variable inertia's effect on the fluctuation", fontsize=9)
    for ax in axes:
        ax.set_xlabel("p_eff [bar]")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 8c, d by p_eff and load: rigid four-cylinder engine with and without the vehicle", fontsize=9)
    fig.tight_layout()
    return FigureOutput([_save(fig, out / "fig8e.png"), write_csv(out / "fig8e.csv", cols)], numbers)


# ------------------------------------------------------------------------------------------
# Fig. 9: mean speed vs p_eff for several parameter values, with sensitivities


FIG9_PANELS = {  # panel: (config, keys set to each value, values, (quantity, symbol, unit, scale)); the paper
    # gives no values, these are ours. Panel a: the paper's "c = c1 = c2", the external damper c of Eq. (6) and every
    # cylinder's c_d at the same value.
    "a": ("four_cylinder_rigid", ("load.damping", "engine.cylinder_damping"), [0.005, 0.02, 0.04],
          ("external damping", "c = c_d", "N m s/rad", 1.0)),
    "b": ("four_cylinder_rigid", ("load.vehicle.rolling_resistance",), [0.008, 0.013, 0.02],
          ("rolling resistance", r"\mu_r", "", 1.0)),
    "c": ("four_cylinder_rigid", ("load.vehicle.drag_coefficient",), [0.25, 0.32, 0.45], ("drag coefficient", "c_D", "", 1.0)),
    "d": ("four_cylinder_flexible", ("crankshaft.output_stiffness",), [0.1e6, 0.3e6, 0.6e6],
          ("output stiffness", "k_0", "MN m/rad", 1e-6)),
    # ours: panel d with the shaft damped as a real crankshaft's
    "e": ("four_cylinder_flexible_damped", ("crankshaft.output_stiffness",), [0.1e6, 0.3e6, 0.6e6],
          ("output stiffness", "k_0", "MN m/rad", 1e-6)),
}
FIG9_INSET = ((5.3, 5.85), (470.0, 490.0))  # p_eff [bar] x mean speed [rad/s]: the k0 = 0.3 MN m/rad fold pair of panel d
FIG9_FOLD_GAP = 0.05  # bar: the elasticity is not drawn this close to a fold, where it is unbounded


FIG9_MAX_POINTS = 3000  # the flexible branches need ~1200 points through their resonances


def _fig9_panels(panels: Sequence[str]) -> list[str]:
    """The Fig. 9 panels asked for; :class:`InputError` naming the valid ones for an unknown one."""
    bad = [q for q in panels if q not in FIG9_PANELS]
    if bad or not panels:
        raise InputError(f"panel {','.join(bad) or repr(panels)}: unknown Fig. 9 panel; valid: {', '.join(FIG9_PANELS)}")
    return list(panels)


def parameter_study_figure(out: Path, panels: Sequence[str] = tuple(FIG9_PANELS), fast: bool = False,
                           max_points: int = FIG9_MAX_POINTS, p_range: tuple[float, float] = (1.5e5, 10e5)) -> FigureOutput:
    """Fig. 9 counterpart: mean speed vs p_eff (continuation) for three values of each panel's
    parameter (top), and the elasticity of the mean speed w.r.t. it along the branch (AD, bottom).

    Writes ``fig9_parameter_study.png`` and per branch ``fig9<panel>_<i>.json`` and ``.csv`` (points
    with ``d_mean_speed/d_KEY`` columns). ``fast``: 32 mesh intervals.
    """
    from .solvers.continuation import continuation

    branches = {}
    for panel in _fig9_panels(panels):
        config_name, keys, values, _ = FIG9_PANELS[panel]
        branches[panel] = []
        for i, value in enumerate(values):
            config = _config(config_name, {key: value for key in keys}, fast)
            branch = continuation(config, P_EFF, *p_range, max_points=max_points, progress=False,
                                  sensitivity_outputs="mean_speed", sensitivity_keys=list(keys))
            branch.save(out / f"fig9{panel}_{i + 1}.json", out / f"fig9{panel}_{i + 1}.csv")
            branches[panel].append(branch)
    return _parameter_study_plot(out, branches)


def replot_parameter_study(out: Path, panels: Sequence[str] = tuple(FIG9_PANELS)) -> FigureOutput:
    """Redraw ``fig9_parameter_study.png`` from the branches stored in ``out`` (``fig9<panel>_<i>.json``
    of :func:`parameter_study_figure`), without solving anything; the numbers are recomputed from them."""
    from .results import Branch

    branches = {}
    for panel in _fig9_panels(panels):
        paths = [out / f"fig9{panel}_{i + 1}.json" for i in range(len(FIG9_PANELS[panel][2]))]
        missing = [str(q) for q in paths if not q.is_file()]
        if missing:
            raise InputError(f"replot: no stored branch {missing[0]}; run the figure first")
        branches[panel] = [Branch.load(q) for q in paths]
    return _parameter_study_plot(out, branches)


def _fold_values(branch) -> np.ndarray:
    """p_eff [bar] of the folds of a branch."""
    return np.array([sp.value / 1e5 for sp in branch.special_points if sp.type == "fold"])


def _parameter_study_plot(out: Path, branches: dict) -> FigureOutput:
    """Fig. 9 from its branches ``{panel: [Branch per value]}``: the PNG and the numbers."""
    from .analysis.modes import modal_damping

    panels = list(branches)
    fig, axes = _subplots(2, len(panels), figsize=(4.4 * len(panels), 7.0), squeeze=False, sharex=True)
    numbers = {}
    for col, panel in enumerate(panels):
        config_name, keys, values, (quantity, symbol, unit, scale) = FIG9_PANELS[panel]
        top, bottom = axes[0, col], axes[1, col]
        inset, drawn = None, []
        if panel == "d":
            inset = top.inset_axes([0.5, 0.06, 0.46, 0.36])
        for i, (value, branch) in enumerate(zip(values, branches[panel])):
            cols = branch.columns()
            p_bar, speed = cols["value"] / 1e5, cols["mean_speed"]
            folds = [sp for sp in branch.special_points if sp.type == "fold"]
            unit_text = f" {unit}" if unit else ""
            label = f"${symbol}$ = {value * scale:g}{unit_text}"
            for ax in (top, inset) if inset is not None else (top,):
                _styled(ax, p_bar, speed, cols["stable"], f"C{i}", label=label if ax is top else None, lw=1.2)
                unstable = cols["stable"] == 0
                ax.plot(p_bar[unstable], speed[unstable], "x", color=f"C{i}", ms=3, mew=0.8)
                ax.plot([sp.value / 1e5 for sp in folds], [sp.mean_speed for sp in folds], "o", color=f"C{i}",
                        mfc="none", ms=5, mew=1.0)
            elasticity = value / speed * sum(cols[f"d_mean_speed/d_{key}"] for key in keys)  # all keys move together
            fold_bar = _fold_values(branch)
            near = np.any(np.abs(p_bar[:, None] - fold_bar[None, :]) < FIG9_FOLD_GAP, axis=1) if fold_bar.size else \
                np.zeros(p_bar.size, dtype=bool)
            drawn.append(np.where(near, np.nan, elasticity))
            bottom.plot(p_bar, drawn[-1], color=f"C{i}", lw=1.2)
            n = f"{panel}{i + 1}"
            numbers.update({f"{n}_last_p_eff_bar": float(p_bar[-1]), f"{n}_last_mean_speed": float(speed[-1]),
                            f"{n}_last_elasticity": float(elasticity[-1]), f"{n}_points": float(len(p_bar)),
                            f"{n}_folds": float(len(folds)), f"{n}_unstable_points": float(np.sum(cols["stable"] == 0))})
            config = _config(config_name, {key: value for key in keys})
            if config.model == "flexible":  # its largest twist and the damping ratio of its first mode
                numbers.update({f"{n}_max_twist": float(np.max(cols["twist_max"])),
                                f"{n}_mode1_damping_ratio": float(modal_damping(config)[1][0])})
        unit_text = f" [{unit}]" if unit else ""
        shaft = config.crankshaft if config.model == "flexible" else None
        damping = "" if shaft is None else \
            rf", $\zeta_0$ = {shaft.output_damping_ratio:g}, $\zeta_1$ = {shaft.throw_damping_ratio:g}"
        top.set_title(f"({panel}) {quantity} ${symbol}${unit_text}{damping}", fontsize=9)
        top.set_ylabel(r"mean speed $\bar\omega$ [rad/s]")
        top.legend(fontsize=7, loc="upper left")
        top.grid(alpha=0.3)
        if inset is not None:
            (x0, x1), (y0, y1) = FIG9_INSET
            inset.set_xlim(x0, x1)
            inset.set_ylim(y0, y1)
            inset.tick_params(labelsize=6)
            inset.grid(alpha=0.3)
            top.indicate_inset_zoom(inset, edgecolor="0.4")
        bottom.set_xlabel(r"$p_{eff}$ [bar]")
        bottom.set_ylabel(rf"elasticity $\partial \ln\bar\omega / \partial \ln {symbol.split(' = ')[0]}$", fontsize=8)
        notes = []
        if any(_fold_values(b).size for b in branches[panel]):
            notes.append(f"not drawn within {FIG9_FOLD_GAP:g} bar of a fold (unbounded there)")
        values_drawn = np.concatenate(drawn)
        values_drawn = values_drawn[np.isfinite(values_drawn)]
        lo, hi = np.percentile(values_drawn, [1, 99])
        if values_drawn.min() < lo - 0.5 * (hi - lo) or values_drawn.max() > hi + 0.5 * (hi - lo):
            pad = 0.5 * (hi - lo)
            bottom.set_ylim(lo - pad, hi + pad)
            notes.append(f"clipped: spikes at resonances reach {values_drawn.min():.3g} … {values_drawn.max():.3g}")
        if notes:
            bottom.set_title("\n".join(notes), fontsize=7)
        bottom.grid(alpha=0.3)
    fig.suptitle("Fig. 9: mean speed vs $p_{eff}$ (solid stable, dashed and x unstable, o folds) "
                 "and its elasticity (AD)", fontsize=10)
    fig.tight_layout()
    files = [_save(fig, out / "fig9_parameter_study.png")]
    files += [out / f"fig9{panel}_{i + 1}.csv" for panel in panels for i in range(len(branches[panel]))]
    return FigureOutput(files, numbers)


def fig9(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 9a-e on 64 mesh intervals, whole branches from 1.5 to 10 bar (the flexible ones take
    ten minutes each: 32 intervals cannot resolve the order-30 vibration of the k0 = 0.6 MN m/rad
    shaft near 1.5 bar, where they give a spurious instability); fast: 3 points from 8 to 10 bar
    on 32 intervals."""
    if fast:
        return parameter_study_figure(out, fast=True, max_points=3, p_range=(8e5, 10e5))
    return parameter_study_figure(out, max_points=FIG9_MAX_POINTS)


# ------------------------------------------------------------------------------------------
# Fig. 10: twist vs p_eff, k0 = 0.6 MN m/rad, two damping ratios


FIG10_CASES = {  # panel: (config, config whose throw damping ratio zeta1 replaces its own): a, b the paper's
    # zeta0 = 0.01, 0.001 with zeta1 = 0.005; c, d the same with the throw sections damped as a real crankshaft's
    "a": ("four_cylinder_flexible_k06_light_damping", None),
    "b": ("four_cylinder_flexible_k06_very_light_damping", None),
    "c": ("four_cylinder_flexible_k06_light_damping", "four_cylinder_flexible_damped"),
    "d": ("four_cylinder_flexible_k06_very_light_damping", "four_cylinder_flexible_damped"),
}
FIG10_RANGE = (5e5, 7.5e5)  # p_eff [Pa]: mean speeds 446-635 rad/s, through the order-6 resonance (533 rad/s)
FIG10_FAST_RANGE = (6.0e5, 6.4e5)


def fig10(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 10a-b: max |theta_N - psi| vs p_eff for k0 = 0.6 MN m/rad and two values of zeta0,
    by continuation (stable solid, unstable dashed); (c, d) the same with the throw sections damped
    as a real crankshaft's (zeta1 of ``four_cylinder_flexible_damped.yaml``). Each title gives the
    damping ratio of the first torsional mode (:func:`enginedyn.analysis.modes.modal_damping`)."""
    from .analysis.modes import modal_damping
    from .solvers.continuation import continuation

    fig, axes = _subplots(2, 2, figsize=(11, 8.0), squeeze=False)
    files, numbers = [], {}
    p_range = FIG10_FAST_RANGE if fast else FIG10_RANGE
    for ax, (panel, (name, damped)) in zip(axes.flat, FIG10_CASES.items()):
        overrides = {} if damped is None else {
            "crankshaft.throw_damping_ratio": _config(damped).crankshaft.throw_damping_ratio}
        config = _config(name, overrides, fast)
        zeta0, zeta1 = config.crankshaft.output_damping_ratio, config.crankshaft.throw_damping_ratio
        mode1 = float(modal_damping(config)[1][0])
        branch = continuation(config, P_EFF, *p_range, max_points=8 if fast else 250, progress=False)
        cols = branch.columns()
        files.append(write_csv(out / f"fig10{panel}.csv", cols))
        _styled(ax, cols["value"] / 1e5, 1e3 * cols["twist_max"], cols["stable"], "k")
        for sp in branch.special_points:
            k = int(np.argmin(np.abs(cols["value"] - sp.value)))
            ax.plot(sp.value / 1e5, 1e3 * cols["twist_max"][k], "o", color="C3", ms=4, mfc="none")
        ax.set_title(rf"({panel}) $\zeta_0$ = {zeta0:g}, $\zeta_1$ = {zeta1:g} (mode 1: {100 * mode1:.2f} %): "
                     f"{int(np.sum(cols['stable'] == 0))} unstable of {len(cols['value'])} points, "
                     f"{len(branch.special_points)} special points", fontsize=8)
        ax.set_xlabel(r"$p_{eff}$ [bar]")
        ax.set_ylabel(r"max $|\theta_4 - \psi|$ [mrad]")
        ax.grid(alpha=0.3)
        k = int(np.argmax(cols["twist_max"]))
        numbers.update({f"{panel}_zeta0": zeta0, f"{panel}_zeta1": zeta1, f"{panel}_mode1_damping_ratio": mode1,
                        f"{panel}_max_twist": float(cols["twist_max"][k]),
                        f"{panel}_p_eff_at_max_twist_bar": float(cols["value"][k] / 1e5),
                        f"{panel}_mean_speed_at_max_twist": float(cols["mean_speed"][k]),
                        f"{panel}_unstable_points": float(np.sum(cols["stable"] == 0)),
                        f"{panel}_points": float(len(cols["value"])),
                        f"{panel}_special_points": float(len(branch.special_points))})
    fig.suptitle("Fig. 10: flexible engine, $k_0$ = 0.6 MN m/rad; (a, b) the paper's $\\zeta_0$, (c, d) with a real "
                 "crankshaft's damping (solid stable, dashed unstable, o special points)", fontsize=9)
    fig.tight_layout()
    files.insert(0, _save(fig, out / "fig10.png"))
    return FigureOutput(files, numbers)


# ------------------------------------------------------------------------------------------
# Figs. 11, 12: misfire (Sec. 5.3), 8 bar


def _misfire(levels: Sequence[float]) -> dict[str, float]:
    return {f"operating_point.misfire.{j + 1}": float(m) for j, m in enumerate(levels)}


MISFIRE_CASES = {  # name: misfire levels of cylinders 1-4
    "healthy": (0, 0, 0, 0),
    "cylinder1": (1, 0, 0, 0), "cylinder2": (0, 1, 0, 0), "cylinder3": (0, 0, 1, 0), "cylinder4": (0, 0, 0, 1),
    "half_13": (0.5, 0, 0.5, 0), "half_all": (0.5, 0.5, 0.5, 0.5), "quarter_all": (0.25, 0.25, 0.25, 0.25),
}


def _misfire_orbits(config_name: str, cases: Sequence[str], fast: bool, p_eff: float | None = None) -> dict:
    """Steady states of the bundled engine (at its 8 bar, or ``p_eff`` [Pa]) for the misfire ``cases``
    (one model, no rebuild; each from the cold start, so that none depends on another's solution)."""
    from .models import build_model
    from .solvers.periodic import steady_state

    model = build_model(_config(config_name, fast=fast))
    at = {} if p_eff is None else {P_EFF: p_eff}
    return {name: steady_state(model, parameters={**_misfire(MISFIRE_CASES[name]), **at}) for name in cases}


def _misfire_numbers(orbits: dict, firing_angles_deg: np.ndarray) -> dict[str, float]:
    """Mean speeds, their relative differences to cylinder 1's misfire, and how far the complete
    misfire of cylinder j is from cylinder 1's signal shifted by the firing angle of j [rad/s]."""
    numbers = {f"{name}_mean_speed": orbit.mean_speed for name, orbit in orbits.items()}
    ref = orbits["cylinder1"]
    for name, orbit in orbits.items():
        numbers[f"{name}_relative_to_cylinder1"] = orbit.mean_speed / ref.mean_speed - 1
    angle = np.linspace(0.0, 720.0, 1441)
    wf1 = ref.waveforms
    for j in range(2, 5):
        if f"cylinder{j}" in orbits:
            wf = orbits[f"cylinder{j}"].waveforms
            mine = np.interp(angle, wf["crank_angle_deg"], wf["speed"], period=720.0)
            shifted = np.interp(angle - firing_angles_deg[j - 1], wf1["crank_angle_deg"], wf1["speed"], period=720.0)
            numbers[f"cylinder{j}_max_deviation_from_shifted_cylinder1"] = float(np.max(np.abs(mine - shifted)))
    return numbers


def fig11(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 11a-b: rigid engine at 8 bar: (a) complete misfire of each cylinder in turn, (b) 50 %
    misfire of cylinders 1 and 3, of all four, and 25 % of all four (ours: the total of (a) and of
    50 % of 1 and 3)."""
    cases = ("cylinder1", "cylinder2", "cylinder3", "cylinder4", "half_13", "half_all", "quarter_all", "healthy")
    orbits = _misfire_orbits("four_cylinder_rigid", cases, fast)
    config = _config("four_cylinder_rigid")
    cols = _waveform_columns(orbits, ["speed"])
    fig, (ax_a, ax_b) = _subplots(1, 2, figsize=(12, 5.0))
    for i, name in enumerate(cases[:4]):
        ax_a.plot(cols["crank_angle_deg"], cols[f"speed_{name}"], color=f"C{i}", lw=1.1,
                  label=f"cylinder {i + 1} misfires: mean {orbits[name].mean_speed:.4f} rad/s")
    for name, style, label in (("half_13", "C0-", "50 % of 1 and 3"), ("half_all", "C3-", "50 % of all four"),
                               ("quarter_all", "C2--", "25 % of all four (ours)")):
        ax_b.plot(cols["crank_angle_deg"], cols[f"speed_{name}"] - orbits[name].mean_speed, style, lw=1.1,
                  label=f"{label}: mean {orbits[name].mean_speed:.4f} rad/s")
    for ax, title, ylabel in ((ax_a, "(a) complete misfire of one cylinder", r"speed $\omega$ [rad/s]"),
                              (ax_b, "(b) partial misfire: speed about its mean", r"$\omega - \bar\omega$ [rad/s]")):
        ax.set_title(title, fontsize=9)
        ax.set_ylabel(ylabel)
        _angle_axis(ax)
        _legend_below(ax)
    fig.suptitle(f"Fig. 11: rigid engine, $p_{{eff}}$ = 8 bar (healthy: {orbits['healthy'].mean_speed:.4f} rad/s)",
                 fontsize=10)
    fig.tight_layout()
    files = [_save(fig, out / "fig11.png"), write_csv(out / "fig11.csv", cols)]
    return FigureOutput(files, _misfire_numbers(orbits, np.degrees(config.firing_angles)))


FIG12_AWAY_P_EFF = 10e5  # Pa: one cylinder's worth of misfire then runs at ~634 rad/s, between the
# first mode's crossings with orders 3.5 (598 rad/s) and 3 (698 rad/s); at 8 bar it runs at order 4's (523 rad/s)
FIG12_SAME_TOTAL = ("cylinder1", "half_13", "quarter_all", "cylinder2", "cylinder3", "cylinder4")  # one cylinder's worth


def _nearest_crossing(crossings: Sequence[dict], speed: float) -> dict:
    """The Campbell crossing of the first mode nearest to ``speed`` [rad/s]."""
    return min((c for c in crossings if c["mode"] == 1), key=lambda c: abs(c["speed_rad_s"] - speed))


def fig12(out: Path, fast: bool = False) -> FigureOutput:
    """Fig. 12a-b: flexible engine (k0 = 0.1 MN m/rad, zeta0 = 0.005) at 8 bar, speeds of every
    throw and the flywheel: (a) healthy, (b) 50 % misfire of cylinders 1 and 3; (c, ours) the
    flywheel speed for one cylinder's worth of misfire distributed three ways, at 8 bar (where the
    misfiring engine runs at the order-4 resonance of the first mode) and (d) at 10 bar, away
    from every resonance of the first mode."""
    from .analysis.modes import modes

    cases = ("healthy", "half_13", "cylinder1", "quarter_all", "cylinder2", "cylinder3", "cylinder4", "half_all")
    orbits = _misfire_orbits("four_cylinder_flexible", cases, fast)
    away = _misfire_orbits("four_cylinder_flexible", FIG12_SAME_TOTAL, fast, FIG12_AWAY_P_EFF)
    config = _config("four_cylinder_flexible")
    crossings = modes(config).campbell
    outputs = ["speed_1", "speed_2", "speed_3", "speed_4", "speed"]
    cols = _waveform_columns(orbits, outputs)
    cols.update({f"{key}_10bar": value for key, value in _waveform_columns(away, outputs).items()
                 if key != "crank_angle_deg"})
    fig, axes = _subplots(1, 4, figsize=(20, 5.4))
    for ax, name, title in ((axes[0], "healthy", "(a) healthy"), (axes[1], "half_13", "(b) 50 % misfire of 1 and 3")):
        for j in range(4):
            ax.plot(cols["crank_angle_deg"], cols[f"speed_{j + 1}_{name}"], color=f"C{j}", lw=0.9, label=f"throw {j + 1}")
        ax.plot(cols["crank_angle_deg"], cols[f"speed_{name}"], "k", lw=1.8, label="flywheel")
        ax.set_title(f"{title}: flywheel mean {orbits[name].mean_speed:.4f} rad/s", fontsize=9)
    numbers = _misfire_numbers(orbits, np.degrees(config.firing_angles))
    for ax, runs, suffix, bar in ((axes[2], orbits, "", 8), (axes[3], away, "_10bar", 10)):
        for name, style, label in (("cylinder1", "C0-", "cylinder 1 misfires"), ("half_13", "C3-", "50 % of 1 and 3"),
                                   ("quarter_all", "C2--", "25 % of all four")):
            ax.plot(cols["crank_angle_deg"], cols[f"speed_{name}{suffix}"], style, lw=1.2,
                    label=f"{label}: mean {runs[name].mean_speed:.4f}")
        crossing = _nearest_crossing(crossings, runs["half_13"].mean_speed)
        offset = runs["half_13"].mean_speed / crossing["speed_rad_s"] - 1
        where = "at" if abs(offset) < 0.01 else f"{100 * abs(offset):.0f} % {'above' if offset > 0 else 'below'}"
        ax.set_title(f"({'c' if bar == 8 else 'd'}, ours) flywheel at {bar} bar, the same total misfire:\n"
                     f"{where} the order-{crossing['order']:g} resonance ({crossing['speed_rad_s']:.0f} rad/s)", fontsize=9)
        tag = f"{bar}bar"
        numbers.update({f"nearest_order_{tag}": crossing["order"], f"nearest_resonance_speed_{tag}": crossing["speed_rad_s"],
                        f"half_13_throw1_range_{tag}": float(np.ptp(runs["half_13"].waveforms["speed_1"]))})
    ref = away["cylinder1"].mean_speed
    for name, orbit in away.items():
        numbers[f"{name}_mean_speed_10bar"] = orbit.mean_speed
        numbers[f"{name}_relative_to_cylinder1_10bar"] = orbit.mean_speed / ref - 1
    for ax in axes:
        ax.set_ylabel(r"speed $\omega$ [rad/s]")
        _angle_axis(ax, "flywheel angle [deg]")
        _legend_below(ax, ncol=3 if ax in axes[:2] else 1)
    fig.suptitle(r"Fig. 12: flexible engine, $k_0$ = 0.1 MN m/rad, $\zeta_0$ = 0.005, $p_{eff}$ = 8 bar (a-c) "
                 r"and 10 bar (d)", fontsize=10)
    fig.tight_layout()
    files = [_save(fig, out / "fig12.png"), write_csv(out / "fig12.csv", cols)]
    numbers["healthy_rigid_minus_flexible_mean_speed"] = (
        _misfire_orbits("four_cylinder_rigid", ("healthy",), fast)["healthy"].mean_speed - orbits["healthy"].mean_speed)
    return FigureOutput(files, numbers)


# ------------------------------------------------------------------------------------------
# Registry


FIGURES: dict[str, Callable[[Path, bool], FigureOutput]] = {
    "fig3": fig3, "fig4": fig4, "fig5": fig5, "fig5_rho005": fig5_rho005, "fig5_soft_coupling": fig5_soft_coupling,
    "sommerfeld_region": sommerfeld_region_figure, "fig6": fig6,
    "fig6_fig4_shaft": fig6_fig4_shaft, "fig7": fig7,
    "fig8a": fig8a, "fig8b": fig8b, "fig8c": fig8c, "fig8d": fig8d, "fig8e": fig8e,
    "fig9": fig9, "fig10": fig10, "fig11": fig11, "fig12": fig12,
}


def select_figures(only: str | Sequence[str] | None) -> list[str]:
    """Figure names from a comma-separated list (``None``: all), in registry order.

    Raises :class:`InputError` naming the valid names for an unknown one.
    """
    if only is None:
        return list(FIGURES)
    names = [n.strip() for n in (only.split(",") if isinstance(only, str) else only) if n.strip()]
    bad = [n for n in names if n not in FIGURES]
    if bad or not names:
        raise InputError(f"only {','.join(bad) or repr(only)}: unknown figure; valid names: {', '.join(FIGURES)}")
    return [n for n in FIGURES if n in names]


def make_figures(out: str | Path, only: str | Sequence[str] | None = None, fast: bool = False,
                 log: TextIO | None = sys.stderr) -> dict[str, FigureOutput]:
    """Write the figures ``only`` (default all) into ``out``, and ``out/figures.json``: per figure
    its files, its numbers, ``fast`` and its wall time [s] (entries of the other figures of the
    registry are kept, in registry order). Progress, one line per figure, goes to ``log``."""
    names = select_figures(only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, summary = {}, {}
    for i, name in enumerate(names, 1):
        t0 = time.perf_counter()
        if log is not None:
            print(f"[{i}/{len(names)}] {name} ...", file=log, flush=True)
        results[name] = FIGURES[name](out, fast)
        wall = time.perf_counter() - t0
        summary[name] = {"files": [p.name for p in results[name].files], "numbers": results[name].numbers,
                         "fast": fast, "wall_time_s": wall}
        if log is not None:
            print(f"[{i}/{len(names)}] {name}: {len(results[name].files)} files in {wall:.1f} s", file=log, flush=True)
    path = out / "figures.json"
    if only is not None and path.exists():  # keep the entries of the figures not made this time
        import json

        merged = {**json.loads(path.read_text()), **summary}
        summary = {n: merged[n] for n in FIGURES if n in merged}
    write_json(path, summary)
    return results


def script_main(names: Sequence[str], description: str) -> None:
    """Command line of a ``scripts/fig*.py``: ``[--out DIR] [--fast]``; makes the figures ``names``
    and prints their numbers."""
    import argparse

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", default=f"results/{names[0]}", help="output directory")
    parser.add_argument("--fast", action="store_true", help="coarse mesh and few points (seconds)")
    args = parser.parse_args()
    for name, result in make_figures(args.out, names, fast=args.fast).items():
        print(f"{name}: " + ", ".join(p.name for p in result.files))
        for key, value in result.numbers.items():
            print(f"  {key} = {value:.10g}")
