"""Derivatives of steady-state outputs with respect to the parameters, through the solution.

The converged collocation solution ``w`` solves ``G(w, p) = 0`` on its mesh. For an output
``y(w, p)`` the implicit function theorem gives

    dy/dp = dy/dp|_w - lambda^T dG/dp,    (dG/dw)^T lambda = (dy/dw)^T,

one adjoint solve per output (the condensed collocation Jacobian, :mod:`.condensation`, shared
by all) and one reverse sweep through the residual for all outputs, whatever the number of
parameters. The
speed and twist extremes are differentiated at their location on the cycle (the envelope
theorem: the location's own change does not count to first order). The mesh is held fixed:
it only follows the kinks, which moves the solution by its discretization error.
"""

from __future__ import annotations

import difflib
import time
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..models import EngineModel, build_model
from ..results import PeriodicOrbit, Sensitivities
from ..physics.cycle import CYCLE
from . import condensation, periodic
from . import orbit as orbits

OUTPUTS = ("mean_speed", "period", "speed_min", "speed_max", "cyclic_irregularity", "twist_max")
DEFAULT_OUTPUTS = {"rigid": ("mean_speed", "cyclic_irregularity", "speed_min"),
                   "flexible": ("mean_speed", "cyclic_irregularity", "twist_max")}


@dataclass(frozen=True, eq=False)
class _Adjoint:
    """Compiled pieces of the adjoint for one steady solver."""

    period: ca.Function  # (w, p, rest) -> (T, dT/dw, dT/dp)
    symbols: tuple  # (w, p, rest, g) for the reverse sweeps
    reverse_sweeps: dict = field(default_factory=dict, repr=False)

    def reverse(self, columns: int) -> ca.Function:
        """(w, p, rest, lam) -> (dG/dp)^T lam for ``columns`` adjoint vectors (built once per count)."""
        if columns not in self.reverse_sweeps:
            w, p, rest, g = self.symbols
            lam = ca.MX.sym("lam", w.size1(), columns)
            self.reverse_sweeps[columns] = ca.Function("residual_reverse", [w, p, rest, lam], [ca.jtimes(g, p, lam, True)])
        return self.reverse_sweeps[columns]


def _adjoint(solver: periodic.SteadySolver, n_p: int) -> _Adjoint:
    """The adjoint's pieces for ``solver`` (built once, kept on it)."""
    key = ("adjoint", n_p)
    if key not in solver.cache:
        solver.cache[key] = _build_adjoint(solver, n_p)
    return solver.cache[key]


def _build_adjoint(solver: periodic.SteadySolver, n_p: int) -> _Adjoint:
    colloc = solver.colloc
    fns = colloc.nlp_functions(n_p)
    w = ca.MX.sym("w", colloc.n_unknowns)
    p = ca.MX.sym("p", n_p)
    rest = ca.MX.sym("rest", solver.layout.size - n_p)  # scale, offset, mesh: the rest of the layout
    p_nlp = ca.vertcat(p, rest)
    t = fns["period"](w, p_nlp)
    return _Adjoint(
        period=ca.Function("period_gradient", [w, p, rest], [t, ca.gradient(t, w), ca.gradient(t, p)]),
        symbols=(w, p, rest, fns["g"](w, p_nlp)),
    )


def select(names: Sequence[str] | str, known: Sequence[str], what: str) -> list[str]:
    """Validated subset of ``known`` (``"all"`` or a list); unknown names are an InputError."""
    if isinstance(names, str):
        names = list(known) if names == "all" else [n.strip() for n in names.split(",") if n.strip()]
    for name in names:
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f"; choose from {', '.join(known)}"
            raise InputError(f"{what}: unknown {what.split('_')[-1].rstrip('s')} {name!r}{hint}")
    if not names:
        raise InputError(f"{what}: empty selection")
    return list(dict.fromkeys(names))


class _Candidates:
    """Partial derivatives of the quantities the outputs are made of, at fixed ``w``.

    A quantity is the period or a global extreme of one orbit state; an extreme reached at
    several equal peaks (a symmetric engine) has one candidate per peak. Every candidate is a
    column ``(value, dy/dw, dy/dp)``; :meth:`add` returns the column indices.
    """

    def __init__(self, colloc, scale: np.ndarray, nodes: np.ndarray, n_p: int):
        self.colloc, self.scale, self.nodes, self.n_p = colloc, scale, nodes, n_p
        self.values: list[float] = []
        self.grad_w: list[np.ndarray] = []
        self.grad_p: list[np.ndarray] = []

    def add(self, value: float, grad_w: np.ndarray, grad_p: np.ndarray) -> int:
        self.values.append(value)
        self.grad_w.append(grad_w)
        self.grad_p.append(grad_p)
        return len(self.values) - 1

    def extreme(self, state: int, sign: float) -> list[int]:
        colloc = self.colloc
        width = (colloc.degree + 1) * colloc.ny
        columns = []
        for value, k, tau in orbits.extrema(colloc.scheme, self.nodes[:, :, state], sign):
            grad = np.zeros(colloc.n_unknowns)
            first = k * width + state
            grad[first:first + width:colloc.ny] = colloc.scheme.interpolation(np.array([tau]))[:, 0] * self.scale[state]
            columns.append(self.add(value, grad, np.zeros(self.n_p)))
        return columns


def _one_sided(values: np.ndarray, total: np.ndarray, columns: list[int], sign: float) -> tuple[float, np.ndarray, np.ndarray]:
    """``(value, right, left)`` derivative rows of a max (``sign`` 1) or min (-1) over tied peaks."""
    rows = total[columns]
    extreme = np.max if sign > 0 else np.min
    other = np.min if sign > 0 else np.max
    return float(values[columns[0]]), extreme(rows, axis=0), other(rows, axis=0)


def _combine(name: str, parts: dict, model: EngineModel) -> tuple[float, np.ndarray, np.ndarray]:
    """``(value, right derivative, left derivative)`` of one output from its quantities."""
    t, dt = parts["period"]
    if name == "period":
        return t, dt, dt
    mean, d_mean = CYCLE / t, -CYCLE / t**2 * dt
    if name == "mean_speed":
        return mean, d_mean, d_mean
    if name in ("speed_max", "speed_min", "twist_max"):
        return parts[name]
    if name == "cyclic_irregularity":
        (hi, hi_r, hi_l), (lo, lo_r, lo_l) = parts["speed_max"], parts["speed_min"]
        value = (hi - lo) / mean
        return value, (hi_r - lo_r) / mean - value / mean * d_mean, (hi_l - lo_l) / mean - value / mean * d_mean
    raise InputError(f"outputs: unknown output {name!r}")


@single_threaded
def sensitivity(
    config: Config | EngineModel,
    *,
    outputs: Sequence[str] | str | None = None,
    keys: Sequence[str] | str = "all",
    orbit: PeriodicOrbit | None = None,
    parameters: dict[str, float] | None = None,
    on_failure: str = "raise",
) -> Sensitivities:
    """Derivatives of steady-state outputs w.r.t. model parameters by algorithmic differentiation.

    Parameters
    ----------
    config
        Validated config or built model whose steady state is differentiated.
    outputs
        Names from :data:`OUTPUTS` (list or comma-separated); default mean_speed,
        cyclic_irregularity and twist_max (flexible) or speed_min (rigid).
    keys
        ``"all"`` or the dotted config keys (list or comma-separated) of the parameters to
        differentiate with respect to.
    orbit
        A converged steady state of this model on the default mesh (skips the steady solve; it
        is re-solved from, as a warm start, when its mesh or parameters differ).
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector.
    on_failure
        When the steady state does not converge: ``"raise"`` :class:`ConvergenceError` (with
        ``.result``: the values, no derivatives), ``"warn"`` or ``"ignore"``, then return that.

    Returns
    -------
    Sensitivities
        Per output its value, ``derivatives`` {key: dy/dkey} in SI units and ``elasticities``
        {key: key/y dy/dkey} (dimensionless).
    """
    check_failure_policy(on_failure)
    model = config if isinstance(config, EngineModel) else build_model(config)
    outputs = select(outputs or DEFAULT_OUTPUTS[model.kind], OUTPUTS, "outputs")
    if model.kind == "rigid" and "twist_max" in outputs:
        raise InputError("outputs: twist_max needs a flexible model (the rigid crankshaft does not twist)")
    keys = select(keys, model.parameter_names, "keys")
    p = model.parameters(parameters)
    solver = periodic.steady_solver(model)
    t0 = time.perf_counter()
    if orbit is None or not _matches(orbit, solver, model, p):
        orbit = periodic.steady_state(model, guess=orbit, parameters=parameters, on_failure="ignore")
    steady_time = time.perf_counter() - t0
    if not orbit.converged:
        values = {name: getattr(orbit, name, float("nan")) for name in outputs}
        result = Sensitivities(values={k: float(v) for k, v in values.items()}, derivatives={}, left_derivatives={}, parameters={},
                               converged=False, config_name=model.config.name, model=model.kind,
                               steady_time=steady_time, derivative_time=0.0)
        return apply_failure_policy(result, on_failure, f"sensitivity: the steady state did not converge (IPOPT {orbit.status})")
    t1 = time.perf_counter()
    n_p = p.size
    adj = _adjoint(solver, n_p)
    colloc = solver.colloc
    w, p_nlp = solver.scaled(orbit.node_values, p, np.asarray(orbit.mesh))
    nlp = solver.layout.unpack(p_nlp)
    nodes = colloc.node_values(solver.node_values(w, p_nlp).ravel())
    cand = _Candidates(colloc, nlp.scale, nodes, n_p)
    rest = p_nlp[n_p:]  # scale, offset, mesh
    period, dt_dw, dt_dp = adj.period(w, nlp.p, rest)
    columns = {"period": [cand.add(float(period), np.asarray(dt_dw).ravel(), np.asarray(dt_dp).ravel())]}
    wanted = set(outputs) | ({"speed_max", "speed_min"} if "cyclic_irregularity" in outputs else set())
    for name, sign in (("speed_max", 1.0), ("speed_min", -1.0)):
        if name in wanted:
            columns[name] = cand.extreme(colloc.ny - 1, sign)
    if "twist_max" in wanted:  # max |theta_N - psi|: the larger of the two extremes, as a maximum
        high, low = cand.extreme(model.cylinders - 1, 1.0), cand.extreme(model.cylinders - 1, -1.0)
        larger = high if abs(cand.values[high[0]]) >= abs(cand.values[low[0]]) else low
        columns["twist_max"] = [cand.add(abs(cand.values[c]), np.sign(cand.values[c]) * cand.grad_w[c],
                                         np.sign(cand.values[c]) * cand.grad_p[c]) for c in larger]
    # adjoint: (dG/dw)^T lam = (dy/dw)^T for every candidate, one condensation
    system = periodic.evaluate_system(solver, w, p_nlp)
    rhs = np.column_stack(cand.grad_w)
    lam = condensation.Condensation(system.j_res, system.j_end, colloc.ny).solve_transposed(rhs)
    total = np.column_stack(cand.grad_p) - np.asarray(adj.reverse(rhs.shape[1])(w, nlp.p, rest, lam))
    total, values = total.T, np.array(cand.values)  # rows: candidates
    parts = {"period": (float(period), total[columns["period"][0]])}
    for name in ("speed_max", "twist_max"):
        if name in columns:
            parts[name] = _one_sided(values, total, columns[name], 1.0)
    if "speed_min" in columns:
        parts["speed_min"] = _one_sided(values, total, columns["speed_min"], -1.0)
    index = [model.parameter_index(k) for k in keys]
    result_values, derivatives, left = {}, {}, {}
    for name in outputs:
        value, right, left_row = _combine(name, parts, model)
        result_values[name] = float(value)
        derivatives[name] = {k: float(right[i]) for k, i in zip(keys, index)}
        kinks = {k: float(left_row[i]) for k, i in zip(keys, index)
                 if abs(right[i] - left_row[i]) > 1e-6 * max(abs(right[i]), abs(left_row[i]))}
        if kinks:
            left[name] = kinks
    return Sensitivities(
        values=result_values,
        derivatives=derivatives,
        left_derivatives=left,
        parameters={k: float(p[i]) for k, i in zip(keys, index)},
        converged=True,
        config_name=model.config.name,
        model=model.kind,
        steady_time=steady_time,
        derivative_time=time.perf_counter() - t1,
    )


def _matches(orbit: PeriodicOrbit, solver: periodic.SteadySolver, model: EngineModel, p: np.ndarray) -> bool:
    """True if ``orbit`` is a converged solution of this solver's NLP at ``p``."""
    if not orbit.converged or orbit.mesh is None or orbit.node_values is None:
        return False
    if np.asarray(orbit.mesh).size != solver.colloc.intervals + 1 or orbit.degree != solver.colloc.degree:
        return False
    stored = np.array([orbit.parameters.get(k, np.nan) for k in model.parameter_names])
    return bool(np.array_equal(stored, p))
