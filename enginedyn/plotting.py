"""Matplotlib plots of results, for notebooks and files.

Every ``plot_*`` function draws into the caller's Axes (``ax``: one Axes, or a sequence or array
of one per panel; another count raises ``ValueError``) or into a new pyplot figure, returns the
Figure and writes an image file only when given ``path``. The library never selects a matplotlib
backend: the command line selects Agg.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .io.files import atomic_write


def axes_for(ax, count: int, **subplots) -> tuple[Figure, list[Axes], bool]:
    """The figure, the ``count`` Axes to draw into and whether the figure is new: those of
    ``ax`` (one Axes or a sequence or array of them), else of ``plt.subplots(**subplots)``."""
    if ax is None:
        fig, axes = plt.subplots(squeeze=False, **subplots)
        return fig, list(axes.flat), True
    axes = list(np.ravel(np.asarray(ax, dtype=object)))
    if len(axes) != count or not all(isinstance(a, Axes) for a in axes):
        raise ValueError(f"ax: this plot needs {count} Axes, got {ax!r}")
    return axes[0].figure.figure, axes, False  # the root figure, also of Axes on a subfigure


def finish_figure(fig: Figure, path: str | Path | None, created: bool) -> Figure:
    """Write ``fig`` to ``path`` atomically (the format from its suffix, PNG without one) when
    given, and then close it if it is ``created`` here."""
    if path is not None:
        path = Path(path)
        fmt = path.suffix.lstrip(".") or "png"
        atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=130, bbox_inches="tight"))
        if created:
            plt.close(fig)
    return fig


def _complete_doc(plot) -> None:
    """Write into ``plot``'s docstring what every plot's shares: the ``path`` entry in place of
    ``{path}`` and the Returns section at its end."""
    path = "Image file to write the figure to (format from the suffix, e.g. ``.png``, ``.pdf``); a\n" \
           "        new figure is closed after writing. Default: no file."
    returns = "\n\n    Returns\n    -------\n    matplotlib.figure.Figure\n        The figure drawn into.\n    "
    if plot.__doc__ is not None:  # None under python -OO
        plot.__doc__ = plot.__doc__.replace("{path}", path).rstrip() + returns


def plot_steady_state(orbit, *, ax: Axes | Sequence[Axes] | None = None, path: str | Path | None = None) -> Figure:
    """Speed vs crank angle over 720 deg (every coordinate), and the twist for a flexible model.

    Parameters
    ----------
    orbit
        A :class:`~enginedyn.results.PeriodicOrbit`.
    ax
        Axes to draw into: one for a rigid model (speed [rad/s]), two for a flexible one (speed
        [rad/s], twist [mrad]). Default: a new figure.
    path
        {path}
    """
    wf = orbit.waveforms
    angle = np.asarray(wf["crank_angle_deg"])
    flexible = orbit.model == "flexible"
    fig, axes, created = axes_for(ax, 2 if flexible else 1, nrows=2 if flexible else 1, ncols=1,
                               figsize=(8, 6 if flexible else 3.8), sharex=True)
    ax = axes[0]
    speeds = sorted(k for k in wf if k.startswith("speed_") and k != "speed_load")
    for key in speeds:
        ax.plot(angle, wf[key], lw=0.9, label=f"throw {key.split('_')[1]}")
    ax.plot(angle, wf["speed"], "k", lw=1.6, label="flywheel / load" if flexible else "crank")
    ax.axhline(orbit.mean_speed, color="0.5", ls=":", lw=0.8)
    ax.set_ylabel("speed [rad/s]")
    ax.set_title(f"{orbit.config_name or 'steady state'}: mean {orbit.mean_speed:.3f} rad/s "
                 f"({orbit.mean_speed_rpm:.0f} rpm), {'stable' if orbit.stable else 'unstable'}", fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    if flexible:
        tw = axes[1]
        for key in sorted(k for k in wf if k.startswith("twist_")):
            tw.plot(angle, 1e3 * np.asarray(wf[key]), lw=0.9, label=key.replace("twist_", "").replace("_", "-"))
        tw.set_ylabel("twist [mrad]")
        tw.legend(fontsize=7, ncol=3)
        tw.grid(alpha=0.3)
    for a in axes:
        a.set_xlim(0, 720)
        a.set_xticks(np.arange(0, 721, 90))
    axes[-1].set_xlabel("crank angle of the flywheel [deg]")
    return finish_figure(fig, path, created)


def plot_branch(branch, *, ax: Axes | None = None, path: str | Path | None = None) -> Figure:
    """Mean speed vs the parameter: stable parts solid, unstable dashed, special points marked.

    Parameters
    ----------
    branch
        A :class:`~enginedyn.results.Branch`.
    ax
        One Axes to draw into (the parameter in SI units vs the mean speed [rad/s]). Default: a
        new figure.
    path
        {path}
    """
    cols = branch.columns()
    value, speed, stable = cols["value"], cols["mean_speed"], cols["stable"].astype(bool)
    fig, (ax,), created = axes_for(ax, 1, figsize=(7, 4.2))
    for k in range(len(value) - 1):
        solid = stable[k] and stable[k + 1]
        ax.plot(value[k:k + 2], speed[k:k + 2], "k-" if solid else "k--", lw=1.4 if solid else 1.0)
    markers = {"fold": "o", "period_doubling": "s", "neimark_sacker": "D", "stall": "x"}
    for sp in branch.special_points:
        ax.plot(sp.value, sp.mean_speed, markers.get(sp.type, "*"), color="C3", ms=7, label=sp.type)
    handles, labels = ax.get_legend_handles_labels()
    if labels:
        unique = dict(zip(labels, handles))
        ax.legend(unique.values(), unique.keys(), fontsize=8)
    ax.set_xlabel(branch.parameter)
    ax.set_ylabel("mean speed [rad/s]")
    ax.set_title(f"{branch.config_name}: {len(value)} points (solid stable, dashed unstable)", fontsize=9)
    ax.grid(alpha=0.3)
    return finish_figure(fig, path, created)


def plot_fold_curve(curve, *, ax: Axes | None = None, path: str | Path | None = None) -> Figure:
    """A fold, period-doubling or Neimark–Sacker curve in the (parameter, parameter2) plane: stable
    orbits (apart from the critical multipliers) solid, unstable dashed, special points marked.

    Parameters
    ----------
    curve
        A :class:`~enginedyn.results.FoldCurve`.
    ax
        One Axes to draw into (both parameters in SI units). Default: a new figure.
    path
        {path}
    """
    cols = curve.columns()
    value, value2, stable = cols["value"], cols["value2"], cols["stable"].astype(bool)
    fig, (ax,), created = axes_for(ax, 1, figsize=(7, 4.2))
    for k in range(len(value) - 1):
        solid = stable[k] and stable[k + 1]
        ax.plot(value[k:k + 2], value2[k:k + 2], "k-" if solid else "k--", lw=1.4 if solid else 1.0)
    for sp in curve.special_points:
        ax.plot(sp.value, sp.value2, "^", color="C3", ms=8, label=sp.type)
    handles, labels = ax.get_legend_handles_labels()
    if labels:
        unique = dict(zip(labels, handles))
        ax.legend(unique.values(), unique.keys(), fontsize=8)
    ax.set_xlabel(curve.parameter)
    ax.set_ylabel(curve.parameter2)
    kind = curve.kind.replace("_", " ").replace("neimark sacker", "Neimark–Sacker")
    ax.set_title(f"{curve.config_name}: {kind} curve, {len(value)} points (solid: the other multipliers stable)", fontsize=9)
    ax.grid(alpha=0.3)
    return finish_figure(fig, path, created)


def plot_tornado(result, *, ax: Axes | Sequence[Axes] | None = None, path: str | Path | None = None,
                 top: int = 12) -> Figure:
    """Tornado plot: the elasticities of every output, largest |elasticity| on top.

    Parameters
    ----------
    result
        A :class:`~enginedyn.results.Sensitivities`.
    ax
        Axes to draw into, one per output with derivatives (in the order of ``result.values``).
        Default: a new figure, titled and laid out; given Axes leave the figure's title and
        layout to the caller.
    path
        {path}
    top
        The number of parameters shown per output (those of largest |elasticity|).
    """
    names = [n for n in result.values if result.derivatives.get(n)]
    fig, axes, created = axes_for(ax, len(names), nrows=1, ncols=len(names), figsize=(4.6 * len(names), 0.32 * top + 1.4))
    for ax, name in zip(axes, names):
        rows = [r for r in result.ranked(name) if r[1] is not None][:top][::-1]
        labels = [key.split(".", 1)[-1] for key, _, _ in rows]
        values = np.array([e for _, e, _ in rows])
        ax.barh(np.arange(len(rows)), values, color=np.where(values >= 0, "C0", "C3"))
        ax.set_yticks(np.arange(len(rows)), labels, fontsize=7)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_title(f"{name} = {result.values[name]:.5g}", fontsize=9)
        ax.set_xlabel("elasticity (p / y) dy/dp", fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    if created:
        fig.suptitle(f"{result.config_name}: sensitivities of the steady state", fontsize=10)
        fig.tight_layout()
    return finish_figure(fig, path, created)


def plot_campbell(result, *, ax: Axes | None = None, path: str | Path | None = None,
                  max_speed_rpm: float = 8000.0) -> Figure:
    """Campbell diagram: natural frequencies (horizontal) and engine orders 0.5..12 (rays) vs speed.

    Crossings inside the speed range are marked; speed [rpm] on the x axis, frequency [Hz] on y.

    Parameters
    ----------
    result
        A :class:`~enginedyn.results.ModalResult`.
    ax
        One Axes to draw into. Default: a new figure.
    path
        {path}
    max_speed_rpm
        The largest engine speed shown [rpm].
    """
    fig, (ax,), created = axes_for(ax, 1, figsize=(7.5, 5))
    rpm = np.array([0.0, max_speed_rpm])
    f = np.asarray(result.natural_frequencies_hz, dtype=float)
    f_top = 1.1 * max(float(f.max()), float(max(result.campbell_orders)) * max_speed_rpm / 60.0)
    for nu in result.campbell_orders:
        whole = float(nu).is_integer()
        ax.plot(rpm, nu * rpm / 60.0, color="0.35" if whole else "0.7", lw=0.8 if whole else 0.5)
        end = min(max_speed_rpm, f_top * 60.0 / nu)
        if whole and nu % 2 == 0:
            ax.text(end, nu * end / 60.0, f"{nu:g}", fontsize=6, color="0.3", ha="left", va="bottom")
    for m, fm in enumerate(f, start=1):
        ax.axhline(fm, color=f"C{(m - 1) % 10}", lw=1.3, label=f"mode {m}: {fm:.1f} Hz")
    inside = [c for c in result.campbell if c["speed_rpm"] <= max_speed_rpm]
    ax.plot([c["speed_rpm"] for c in inside], [c["frequency_hz"] for c in inside], "o", ms=3.5, color="C3",
            mfc="none", label="crossings")
    ax.set_xlim(0, max_speed_rpm)
    ax.set_ylim(0, f_top)
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"{result.config_name or 'Campbell diagram'}: orders 0.5-12 (labels every 2nd)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    return finish_figure(fig, path, created)


# Line styles of overlapping curves: a wide pale band under a thin dark line keeps both visible;
# unstable parts are dashed (dotted on a band), with dash lengths that differ between curves.
_BAND = {"lw": 4.5, "alpha": 0.35, "unstable": (0, (1.0, 1.0))}
_THIN = {"lw": 1.2, "alpha": 1.0, "unstable": (0, (4.0, 2.0))}
_MEDIUM = {"lw": 2.2, "alpha": 0.7, "unstable": (0, (2.5, 1.5))}
_CURVE_STYLES = {1: _BAND, 2: _BAND, 3: _THIN, 4: _THIN}  # curve numbers of Figs. 4, 6
_FAMILY_STYLES = (_BAND, _MEDIUM, _THIN)  # the curves of one panel of Fig. 7, in order


def _stability_runs(x, y, stable, ax, color, style, label):
    """Plot ``y(x)``, solid where stable and in ``style["unstable"]`` where not, one line per run of
    equal stability (runs share their end points, so that dashes show)."""
    edges = [0, *(np.flatnonzero(stable[1:] != stable[:-1]) + 1), len(stable)]
    for first, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        part = slice(max(lo - 1, 0), hi)
        ax.plot(x[part], y[part], linestyle="-" if stable[lo] else style["unstable"], color=color, lw=style["lw"],
                alpha=style["alpha"], label=label if first == 0 else None, solid_capstyle="butt")


def plot_frequency_response(curves, *, ax: Axes | Sequence[Axes] | None = None, path: str | Path | None = None,
                            title: str = "", sigma_range: tuple[float, float] | None = None,
                            rho_per_bar: float | None = None) -> Figure:
    """Frequency-response diagram (paper Figs. 4, 6): (a) order-1 twist amplitude vs detuning sigma,
    (b) sigma vs p_eff. Stable parts solid, unstable dashed; curves 1 and 2 as wide pale bands
    under the thin lines of curves 3 and 4, so that coinciding curves stay visible.

    Parameters
    ----------
    curves
        :class:`~enginedyn.analysis.frequency_response.ResponseCurve` objects, one color each.
    ax
        Two Axes to draw into: (a) and (b). Default: a new figure, titled and laid out; given
        Axes leave the figure's title and layout to the caller.
    path
        {path}
    title
        Start of the figure title (new figures only).
    sigma_range
        Detuning range shown (x of (a), y of (b)). Default: the data's.
    rho_per_bar
        rho_hat per bar of p_eff: with it, (b) has a rho_hat axis on top. Default: none.
    """
    fig, (ax_a, ax_b), created = axes_for(ax, 2, nrows=1, ncols=2, figsize=(11, 4.3))
    for curve in sorted(curves, key=lambda c: _CURVE_STYLES.get(c.number, _THIN)["lw"], reverse=True):
        color, style = f"C{curve.number - 1}", _CURVE_STYLES.get(curve.number, _THIN)
        for seg in np.unique(curve.segment):
            mask = curve.segment == seg
            label = curve.label if seg == curve.segment.min() else None
            sig, st = curve.sigma[mask], curve.stable[mask]
            _stability_runs(sig, curve.twist_amplitude[mask], st, ax_a, color, style, label)
            _stability_runs(curve.p_eff[mask] / 1e5, sig, st, ax_b, color, style, None)
    for ax in (ax_a, ax_b):
        ax.grid(alpha=0.3)
    if sigma_range is not None:
        ax_a.set_xlim(*sigma_range)
        ax_b.set_ylim(*sigma_range)
    ax_a.set_xlabel("detuning σ = (ω − 1)/ε")
    ax_a.set_ylabel("order-1 twist amplitude |θ − ψ| [rad]")
    handles, labels = ax_a.get_legend_handles_labels()
    order = np.argsort(labels)
    ax_a.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=7)
    ax_b.set_xlabel("mean effective pressure $p_{eff}$ [bar]")
    ax_b.set_ylabel("detuning σ of the mean speed")
    if rho_per_bar is not None:
        top = ax_b.secondary_xaxis("top", functions=(lambda p: p * rho_per_bar, lambda r: r / rho_per_bar))
        top.set_xlabel("ρ̂ (the paper's Fig. 4b abscissa)", fontsize=8)
    if created:
        fig.suptitle(f"{title} (solid stable, dashed or dotted unstable)", fontsize=9)
        fig.tight_layout(rect=(0, 0, 1, 0.96))
    return finish_figure(fig, path, created)


def plot_response_families(panels, *, ax: Axes | Sequence[Axes] | None = None, path: str | Path | None = None,
                           title: str = "") -> Figure:
    """Side-by-side frequency responses (paper Fig. 7): order-1 twist amplitude [rad] vs detuning sigma,
    stable solid, unstable dashed; the curves of a panel in decreasing width (a pale band, a
    medium and a thin line), so that coinciding parts stay visible.

    Parameters
    ----------
    panels
        ``[(panel title, [(label, ResponseCurve), ...]), ...]``, one panel each.
    ax
        Axes to draw into, one per panel. Default: a new figure, titled; given Axes leave the
        figure's title to the caller.
    path
        {path}
    title
        Start of the figure title (new figures only).
    """
    fig, axes, created = axes_for(ax, len(panels), nrows=1, ncols=len(panels), figsize=(5.5 * len(panels), 4.2))
    for ax, (panel_title, family) in zip(axes, panels):
        for n, (label, curve) in enumerate(family):
            style = _FAMILY_STYLES[min(n, len(_FAMILY_STYLES) - 1)]
            for seg in np.unique(curve.segment):
                mask = curve.segment == seg
                _stability_runs(curve.sigma[mask], curve.twist_amplitude[mask], curve.stable[mask], ax, f"C{n}", style,
                                label if seg == curve.segment.min() else None)
        ax.set_title(panel_title, fontsize=9)
        ax.set_xlabel("detuning σ = (ω − 1)/ε")
        ax.set_ylabel("order-1 twist amplitude |θ − ψ| [rad]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if created:
        fig.suptitle(f"{title} (solid stable, dashed or dotted unstable)", fontsize=9)
    return finish_figure(fig, path, created)


def plot_identification(result, *, ax: Axes | Sequence[Axes] | None = None, path: str | Path | None = None) -> Figure:
    """Measured (cycle-averaged) vs fitted speed over the cycle, and the levels with their 95 % intervals.

    Parameters
    ----------
    result
        A :class:`~enginedyn.results.MisfireEstimate`.
    ax
        Two Axes to draw into: the speeds [rad/s] over the cycle, the misfire level per cylinder.
        Default: a new figure (widths 3:1), laid out; given Axes leave the layout to the caller.
    path
        {path}
    """
    fig, (ax, bars), created = axes_for(ax, 2, nrows=1, ncols=2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 1]})
    angle = np.asarray(result.fit_angle_deg)
    order = np.argsort(angle)
    ax.plot(angle[order], np.asarray(result.fit_measured)[order], ".", ms=3, color="0.4", label="measured (mean over cycles)")
    ax.plot(angle[order], np.asarray(result.fit_predicted)[order], "-", lw=0.8, color="C0", label="fit, as the sensor shows it")
    ax.plot(angle[order], np.asarray(result.fit_model)[order], "-", lw=1.4, color="C3", label="fitted model speed")
    ax.set_xlabel("flywheel angle at the end of the tooth interval [deg]")
    ax.set_ylabel("speed [rad/s]")
    ax.set_xlim(0, 720)
    ax.set_xticks(np.arange(0, 721, 90))
    ax.set_title(f"{result.config_name}: residual RMS {result.residual_rms:.3g} rad/s", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    m = np.asarray(result.misfire)
    ci = np.asarray(result.misfire_ci95)
    cyl = np.arange(1, m.size + 1)
    bars.bar(cyl, m, color="C1")
    bars.errorbar(cyl, m, yerr=[m - ci[:, 0], ci[:, 1] - m], fmt="none", ecolor="k", capsize=4)
    bars.set_ylim(0, 1)
    bars.set_xticks(cyl)
    bars.set_xlabel("cylinder")
    bars.set_ylabel("misfire level (95 % interval)")
    bars.set_title(f"load torque {result.load_torque:.3g} N m" + ("" if result.distinguishable else "; levels NOT distinguishable"),
                   fontsize=8)
    if created:
        fig.tight_layout()
    return finish_figure(fig, path, created)


def plot_cycles(result, *, ax: Axes | Sequence[Axes] | None = None, path: str | Path | None = None) -> Figure:
    """Measured and fitted speed over time, and the misfire level of every cylinder in every cycle.

    Parameters
    ----------
    result
        A :class:`~enginedyn.results.CycleEstimate` (``identify --per-cycle``).
    ax
        Two Axes to draw into: the speeds [rad/s] against time, the map of the levels (cycles
        across, cylinders up; a misfired cylinder, whose interval lies above 0.5, marked x).
        Default: a new figure, laid out; given Axes leave the layout to the caller.
    path
        {path}
    """
    fig, (ax, levels_ax), created = axes_for(ax, 2, nrows=2, ncols=1, figsize=(11, 6), gridspec_kw={"height_ratios": [3, 2]})
    t = np.asarray(result.fit_time_s)
    ax.plot(t, np.asarray(result.fit_measured), ".", ms=2, color="0.4", label="measured (mean over each tooth interval)")
    ax.plot(t, np.asarray(result.fit_predicted), "-", lw=0.8, color="C0", label="fit, as the sensor shows it")
    for c in result.cycles:
        ax.axvline(c["start_time_s"], color="0.8", lw=0.5, zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [rad/s]")
    ax.set_title(f"{result.config_name}: residual RMS {result.residual_rms:.3g} rad/s, load torque "
                 f"{result.load_torque:.4g} N m", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    m = result.levels()
    index = [c["index"] for c in result.cycles]
    image = levels_ax.imshow(m.T, origin="lower", aspect="auto", cmap="viridis", vmin=0.0, vmax=1.0,
                             extent=(index[0] - 0.5, index[-1] + 0.5, 0.5, m.shape[1] + 0.5), interpolation="nearest")
    for cycle, cylinder in result.misfires():
        levels_ax.plot(cycle, cylinder, "x", color="red", ms=9, mew=2)
    levels_ax.set_xlabel("cycle")
    levels_ax.set_ylabel("cylinder")
    levels_ax.set_yticks(np.arange(1, m.shape[1] + 1))
    levels_ax.set_title(f"misfire level, 1 - imep / p_eff ({len(result.misfires())} misfired: x)", fontsize=9)
    fig.colorbar(image, ax=levels_ax, label="misfire level")
    if created:
        fig.tight_layout()
    return finish_figure(fig, path, created)


def plot_map(result, output: str | None = None, *, x: str | None = None, y: str | None = None, state: int = 0,
             ax: Axes | None = None, path: str | Path | None = None) -> Figure:
    """Heat map of one output of an engine map over two grid axes, with the stability boundary.

    Parameters
    ----------
    result
        An :class:`~enginedyn.scale.engine_map.EngineMap` (a map over a grid).
    output : str, optional
        The output column drawn (default: the map's first output).
    x, y : str, optional
        The grid keys on the axes (default: the fastest key on x, the next on y); any further
        keys are held at their first value. A map of one key is drawn as a line.
    state : int
        Which of coexisting steady states is drawn: 0 the first along the row's branch.
    ax
        One Axes to draw into. Default: a new figure.
    path
        Image file to write the figure to (format from the suffix); a new figure is closed after
        writing. Default: no file.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into; the boundary between stable and unstable states (the 0.5 level of
        ``stable``) is a white line, failed points are left blank.
    """
    keys = list(result.axes)
    if not keys:
        raise ValueError("result: a heat map needs a map over a grid (axes), not a list of points")
    output = output or result.outputs[0]
    if output not in result.table.columns:
        raise ValueError(f"output: {output!r} is not a column of this map; one of {', '.join(result.outputs)}")
    table = result.table[result.table["state"] == state]
    x = x or keys[-1]
    fig, (ax,), created = axes_for(ax, 1, figsize=(7, 4.8))
    values = table[output].astype(float)
    if len(keys) == 1:
        order = np.argsort(table[x].to_numpy())
        ax.plot(table[x].to_numpy()[order], values.to_numpy()[order], "k.-")
        ax.set_xlabel(x)
        ax.set_ylabel(output)
        ax.grid(alpha=0.3)
        return finish_figure(fig, path, created)
    y = y or next(k for k in reversed(keys) if k != x)
    for key in keys:
        if key not in (x, y):
            table = table[table[key] == result.axes[key][0]]
    xs, ys = np.asarray(result.axes[x]), np.asarray(result.axes[y])
    grid = np.full((ys.size, xs.size), np.nan)
    stable = np.full_like(grid, np.nan)
    col, row = np.searchsorted(np.sort(xs), table[x]), np.searchsorted(np.sort(ys), table[y])
    xs, ys = np.sort(xs), np.sort(ys)
    grid[row, col] = table[output].astype(float).to_numpy()
    if "stable" in table.columns:
        stable[row, col] = table["stable"].astype(float).to_numpy()
    mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(grid), shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=output)
    if np.nanmin(stable, initial=np.inf) < 0.5 < np.nanmax(stable, initial=-np.inf) and min(xs.size, ys.size) > 1:
        ax.contour(xs, ys, np.ma.masked_invalid(stable), levels=[0.5], colors="w", linewidths=1.8)
        ax.plot([], [], "w-", label="stability boundary")
        ax.legend(fontsize=8, loc="best", facecolor="0.5")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{result.config_name}: {output} (state {state})", fontsize=9)
    return finish_figure(fig, path, created)


for _plot in (plot_steady_state, plot_branch, plot_fold_curve, plot_tornado, plot_campbell, plot_frequency_response,
              plot_response_families, plot_identification, plot_cycles):
    _complete_doc(_plot)
del _plot
