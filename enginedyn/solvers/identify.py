"""Misfire levels and load torque from a measured speed trace, by least squares (docs/identification.md).

One NLP: the collocation unknowns of the periodic steady state, the levels ``m_j`` in [0, 1] and
the constant load torque ``beta0``, with the collocation equations as constraints and the
whitened misfit of the predicted speeds as objective, solved by IPOPT with a Gauss–Newton
Hessian. The data enter through the mean speed of every edge-to-edge interval of the cycle
(rows at the same place in the cycle averaged over the cycles, weighted by their count: the
same least squares as all rows, since the steady state repeats every cycle).

The statistical model (that of :func:`enginedyn.sensors.synthetic_trace`):
``v = f(theta) (1 - (e_end - e_start) / step) + noise``: white noise of standard deviation
``sigma`` (estimated from the scatter between cycles) and, optionally, tooth errors ``e_k``
(one per edge, repeated every revolution) with a known standard deviation (``tooth_error_deg``).
The tooth errors are unknowns of the fit with that prior, which makes the estimate the
generalized least squares one, efficient for this model. The 95 % intervals come from the
Gauss–Newton covariance of (m, beta0) with the collocation unknowns and the tooth errors
eliminated; :func:`cramer_rao_bound` is the same matrix at given true values.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Sequence

import casadi as ca
import numpy as np

from ..blas import single_threaded
from ..config import Config
from ..errors import ConfigError, ConvergenceError, InputError, apply_failure_policy, check_failure_policy
from ..io.traces import Trace
from ..models import EngineModel, build_model
from ..physics.cycle import CYCLE, CYCLE_DEG
from ..results import MisfireEstimate
from ..sensors.trace import DEFAULT_TOOTH_ERROR_DEG
from . import periodic
from .collocation import PeriodicCollocation
from .condensation import Condensation
from .fit_keys import TDC_OFFSET_KEY, FitKey, constant_load_entry, fit_keys, tdc_start_shift
from .layout import VectorLayout
from .orbit import TIME_GAUSS_POINTS, time_matrices

WIDE_INTERVAL = 0.2  # a 95 % interval wider than this cannot tell a misfiring cylinder from a healthy one
Z95 = 1.959963984540054
TWIST_WINDOW = 0.2  # [rad] the largest twist |theta_1 - psi| a crank-location fit covers (Eq. 4)
CRANK_NLP_NEWTON = 5  # Newton steps for throw 1's passage angles in the NLP (quadratic: the last is at rounding)
SINGULAR = 1e-12  # an eigenvalue of the correlation-scaled information below this times the largest: no information


# ------------------------------------------------------------------------------------------
# The data: mean speed of every edge-to-edge interval of the cycle


@dataclass(frozen=True)
class TraceData:
    """A trace reduced to its distinct intervals of the cycle.

    ``start``/``step`` [rad]: interval start modulo 720 deg and width; ``mean`` [rad/s] the mean
    over the rows of that interval, ``count`` their number; ``edge_start``/``edge_end`` index
    the interval's edges by their angle modulo 360 deg (the tooth errors repeat every
    revolution); ``sigma`` [rad/s] the noise standard deviation from the scatter between
    cycles (None with one cycle), with ``sigma_dof`` degrees of freedom.
    """

    start: np.ndarray
    step: np.ndarray
    mean: np.ndarray
    count: np.ndarray
    edge_start: np.ndarray
    edge_end: np.ndarray
    n_edges: int
    sigma: float | None
    sigma_dof: int
    rows: int
    scatter: float  # sum of squared deviations of the rows from their interval's mean [rad^2/s^2]
    instantaneous: bool = False  # the rows are the speed at their angle, not the mean since the previous row

    @classmethod
    def from_trace(cls, trace: Trace) -> "TraceData":
        angle, speed = trace.crank_angle_deg, trace.speed_rad_s
        starts, ends, values = angle[:-1], angle[1:], speed[1:]  # row i: mean speed since row i - 1
        key_start = np.round(np.mod(starts, CYCLE_DEG), 6)
        key_step = np.round(ends - starts, 6)
        keys, inverse, count = np.unique(np.column_stack([key_start, key_step]), axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.ravel()
        mean = np.bincount(inverse, weights=values) / count
        scatter = float(np.sum((values - mean[inverse]) ** 2))
        dof = int(values.size - keys.shape[0])
        edge_keys = np.round(np.mod(np.concatenate([keys[:, 0], keys[:, 0] + keys[:, 1]]), 360.0), 6)
        edge_keys[edge_keys == 360.0] = 0.0
        edges, edge_index = np.unique(edge_keys, return_inverse=True)
        n = keys.shape[0]
        return cls(
            start=np.radians(keys[:, 0]), step=np.radians(keys[:, 1]), mean=mean, count=count.astype(float),
            edge_start=edge_index[:n], edge_end=edge_index[n:], n_edges=int(edges.size),
            sigma=math.sqrt(scatter / dof) if dof > 0 else None, sigma_dof=dof, rows=int(values.size), scatter=scatter,
            instantaneous=getattr(trace, "speed_kind", "mean") == "instantaneous",
        )

    @property
    def structure(self) -> bytes:
        """What the compiled NLP depends on (the intervals and edges, not the speeds)."""
        return b"".join(a.tobytes() for a in (self.start, self.step, self.edge_start, self.edge_end)) + bytes([self.instantaneous])


# ------------------------------------------------------------------------------------------
# Passages of the edges off the mesh: a wheel on throw 1 (the NLP's orbit passes a measured
# angle where theta_1 = psi + z_1(psi) does) or a fitted TDC offset (the edges shifted)


@dataclass(frozen=True)
class EdgePassage:
    """Where a collocated orbit passes angles near the edge angles ``angle`` [rad]: throw 1 of a
    flexible orbit, or the load angle at edges shifted by a fitted TDC offset.

    Every edge is given the mesh pieces that meet ``[u - W, u + W]`` (W = TWIST_WINDOW) as terms
    (edge, piece, unwrapped bounds ``lo``, ``hi``); ``anchor`` [rad] is the lower bound of its
    first. On them a continuous piecewise polynomial f is ``f(psi) = sum over the edge's terms of
    P_k(clip(psi, lo, hi)) - sum over all but the first of P_k(lo)``, exact for psi in the window.
    """

    angle: np.ndarray  # (n_u,)
    anchor: np.ndarray  # (n_u,)
    edge: np.ndarray  # (n_t,) the term's edge
    piece: np.ndarray  # (n_t,) its interval of the mesh (modulo K)
    lo: np.ndarray  # (n_t,)
    hi: np.ndarray  # (n_t,)
    first: np.ndarray  # (n_t,) bool: the edge's first term

    @classmethod
    def build(cls, mesh: np.ndarray, angles: np.ndarray) -> "EdgePassage":
        mesh = np.asarray(mesh, dtype=float)
        k_n, period = mesh.size - 1, mesh[-1] - mesh[0]

        def boundary(x: np.ndarray, side: str) -> np.ndarray:
            """Index m of the periodic mesh boundaries b_m: the last <= x (``right``) or the first >= x (``left``)."""
            r = np.floor((x - mesh[0]) / period)
            i = np.searchsorted(mesh, x - r * period, side=side) - (side == "right")
            return (r * k_n + i).astype(int)

        def bound(m: np.ndarray) -> np.ndarray:
            return mesh[m % k_n] + period * (m // k_n)

        m_lo, m_hi = boundary(angles - TWIST_WINDOW, "right"), boundary(angles + TWIST_WINDOW, "left")
        counts = m_hi - m_lo
        edge = np.repeat(np.arange(angles.size), counts)
        m = m_lo[edge] + np.arange(edge.size) - np.repeat(np.cumsum(counts) - counts, counts)
        return cls(angle=angles, anchor=bound(m_lo), edge=edge, piece=m % k_n, lo=bound(m), hi=bound(m + 1),
                   first=m == m_lo[edge])

    def polynomials(self, scheme, nodes: ca.MX) -> tuple[ca.MX, ca.MX]:
        """Every term's polynomial in tau (n_t, d + 1; highest power first) from one state's node
        values (K (d + 1)), and the sum per edge of its pieces' start values but the first's (n_u)."""
        width = scheme.degree + 1
        values = ca.reshape(nodes, width, -1).T  # (K, d + 1)
        coefficients = ca.mtimes(values[self.piece.tolist(), :], ca.DM(scheme.monomial))
        start = values[self.piece.tolist(), 0]
        later = np.flatnonzero(~self.first)
        rest = ca.DM.triplet(self.edge[later].tolist(), later.tolist(), ca.DM.ones(later.size), self.angle.size, self.edge.size)
        return coefficients, ca.mtimes(rest, start)

    def _tau(self, psi: ca.MX) -> ca.MX:
        """Each term's local coordinate of its edge's ``psi``, clipped to the piece."""
        at = psi[self.edge.tolist()]
        return (ca.fmin(ca.fmax(at, self.lo), self.hi) - self.lo) / (self.hi - self.lo)

    def _sum(self, terms: ca.MX) -> ca.MX:
        """(n_u,) the sum of ``terms`` (n_t) over each edge's."""
        g = ca.DM.triplet(self.edge.tolist(), list(range(self.edge.size)), ca.DM.ones(self.edge.size), self.angle.size,
                          self.edge.size)
        return ca.mtimes(g, terms)

    def value(self, polynomials: tuple[ca.MX, ca.MX], psi: ca.MX) -> ca.MX:
        """The state with ``polynomials`` at each edge's ``psi`` (n_u, in its window)."""
        coefficients, base = polynomials
        return self._sum(_horner(coefficients, self._tau(psi))) - base

    def slope(self, polynomials: tuple[ca.MX, ca.MX], psi: ca.MX) -> ca.MX:
        """d/dpsi of that state at ``psi``: the derivative of the piece that holds it."""
        coefficients, _ = polynomials
        degree = coefficients.size2() - 1
        derivative = coefficients[:, :degree] * ca.repmat(ca.DM(np.arange(degree, 0, -1)).T, coefficients.size1(), 1)
        at = psi[self.edge.tolist()]
        inside = ca.logic_and(at >= self.lo, at < self.hi)
        return self._sum(inside * _horner(derivative, self._tau(psi)) / (self.hi - self.lo))

    def newton(self, z1: tuple[ca.MX, ca.MX], psi: ca.MX, target) -> ca.MX:
        """One Newton step from ``psi`` (n_u) towards theta_1 = psi + z_1(psi) = ``target`` (each edge's, in its window)."""
        return psi - (psi + self.value(z1, psi) - target) / (1 + self.slope(z1, psi))

    def times(self, omega_l: tuple[ca.MX, ca.MX], psi: ca.MX) -> ca.MX:
        """Time [s] from each edge's anchor to its ``psi``: Gauss quadrature of 1/omega_L on each piece."""
        coefficients, _ = omega_l
        tau_end = self._tau(psi)
        gx, gw = np.polynomial.legendre.leggauss(TIME_GAUSS_POINTS)
        per_term = 0
        for x, weight in zip((gx + 1) / 2, gw):
            per_term = per_term + weight / _horner(coefficients, x * tau_end)
        return self._sum(tau_end * (self.hi - self.lo) / 2 * per_term)


def _horner(coefficients: ca.MX, x: ca.MX) -> ca.MX:
    """Row-wise polynomials ``coefficients`` (n, m; highest power first) at ``x`` (n,)."""
    y = coefficients[:, 0]
    for i in range(1, coefficients.size2()):
        y = y * x + coefficients[:, i]
    return y


def passage_intervals(scheme, mesh: np.ndarray, data: TraceData, y_nodes: ca.MX, *, crank: bool,
                      shift=0.0) -> tuple[ca.MX, ca.MX]:
    """The time [s] of every interval of the trace between the orbit's passages of its edges
    moved by ``-shift`` [rad] (a TDC offset: the model's angle of an edge at ``theta`` is
    ``theta - shift``), and the speed at each interval's end passage, for the orbit's node values
    ``y_nodes`` (K (d + 1), ny). ``crank``: the passages of throw 1 (Eq. 4: theta_1 = psi + z_1),
    by Newton's method, all steps but the last without derivatives, so that the last gives the
    derivative of the root (implicit function theorem) at the cost of one step; else of the
    flywheel (the load angle itself).
    """
    ny = y_nodes.size2()
    end = data.start + data.step
    keys = np.mod(np.round(np.degrees(np.mod(np.concatenate([data.start, end]), CYCLE)), 6), CYCLE_DEG)
    edges, inverse = np.unique(keys, return_inverse=True)
    passage = EdgePassage.build(mesh, np.radians(edges))
    i_start, i_end = inverse[:data.start.size], inverse[data.start.size:]
    wrap = np.round((end - passage.angle[i_end]) / CYCLE)  # the end edge a cycle on
    omega_l = passage.polynomials(scheme, y_nodes[:, ny - 1])
    target = ca.DM(passage.angle) - shift
    if crank:
        z1, omega_1 = (passage.polynomials(scheme, y_nodes[:, j]) for j in (0, ny // 2))
        psi = target - passage.value(z1, target)
        for _ in range(CRANK_NLP_NEWTON - 1):
            psi = passage.newton(z1, psi, target)
        psi = passage.newton(z1, ca.stop_diff(psi, 1), target)
    else:
        omega_1, psi = omega_l, target
    to_psi = passage.times(omega_l, psi)
    qm, wm = time_matrices(scheme, mesh, passage.anchor[i_start], passage.anchor[i_end] + CYCLE * wrap)
    anchors = ca.mtimes(ca.sparsify(ca.DM(wm)), 1.0 / ca.mtimes(ca.sparsify(ca.DM(qm)), y_nodes[:, ny - 1]))
    dt = anchors + to_psi[i_end.tolist()] - to_psi[i_start.tolist()]
    return dt, passage.value(omega_1, psi)[i_end.tolist()]


# ------------------------------------------------------------------------------------------
# Parameters fitted: misfire levels and the constant load torque, as a map into p


@dataclass(frozen=True)
class _ParameterMap:
    """``p = base + embed @ theta`` with ``theta = (m_1..m_N, beta0, fitted keys)``; the NLP's unknowns are ``theta / scale``."""

    base: np.ndarray
    embed: np.ndarray  # (n_p, N + 1 + F)
    scale: np.ndarray  # (N + 1 + F,)
    beta0_config: float
    fitted: tuple[FitKey, ...] = ()

    def parameters(self, theta: np.ndarray) -> np.ndarray:
        return self.base + self.embed @ np.asarray(theta, dtype=float)

    def theta(self, misfire, beta0: float) -> np.ndarray:
        """theta with the given levels and beta0, the fitted keys at their start values."""
        return np.concatenate([np.broadcast_to(np.asarray(misfire, dtype=float), (self.cylinders,)), [beta0],
                               [f.start for f in self.fitted]])

    @property
    def cylinders(self) -> int:
        return self.scale.size - 1 - len(self.fitted)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the scaled theta: levels in [0, 1], beta0 free, the fitted keys in their schema's range."""
        n = self.cylinders
        lower = np.concatenate([np.zeros(n), [-np.inf], [f.lower / f.scale for f in self.fitted]])
        upper = np.concatenate([np.ones(n), [np.inf], [f.upper / f.scale for f in self.fitted]])
        return lower, upper


def reserved_keys(model: EngineModel, p: np.ndarray) -> dict[str, str]:
    """The keys that ``fit`` may not name (steady and per-cycle fits), with the reason."""
    reserved = {f"operating_point.misfire.{j + 1}": "the misfire levels are always fitted"
                for j in range(model.cylinders)}
    try:
        carrier = constant_load_entry(model, p)[0]
    except InputError:
        carrier = None
    if carrier is not None:
        reserved[carrier] = "it carries the constant load torque, always fitted (load_torque)"
        beta0 = model.derived(p)["load_constant"]
        for i, key in enumerate(model.parameter_names):  # a vehicle's mass, wheel radius, ... move beta0 too
            bumped = p.copy()
            bumped[i] += 1e-6 * max(abs(p[i]), 1.0)
            if key != carrier and model.derived(bumped)["load_constant"] != beta0:
                reserved[key] = f"it changes the constant load torque, which {carrier} carries in the fit"
    reserved |= {k: "a number of the sensor, not of the trace's model" for k in model.parameter_names
                 if k.startswith("sensor.") and k != TDC_OFFSET_KEY}
    return reserved


def parameter_map(model: EngineModel, p: np.ndarray, fitted: Sequence[FitKey] = ()) -> _ParameterMap:
    n, k = model.cylinders, len(fitted)
    embed = np.zeros((p.size, n + 1 + k))
    base = p.copy()
    for j in range(n):
        i = model.parameter_index(f"operating_point.misfire.{j + 1}")
        embed[i, j] = 1.0
        base[i] = 0.0
    beta0 = model.derived(p)["load_constant"]
    try:
        key, offset, per_beta0 = constant_load_entry(model, p)
    except InputError as exc:
        raise InputError(f"identify: {exc}") from None
    i = model.parameter_index(key)
    embed[i, n], base[i] = per_beta0, offset
    for c, f in enumerate(fitted):
        if f.index >= 0:  # (the TDC offset is no parameter of the dynamics)
            embed[f.index, n + 1 + c], base[f.index] = 1.0, 0.0
    scale = np.concatenate([np.ones(n), [max(abs(beta0), 1.0)], [f.scale for f in fitted]])
    return _ParameterMap(base=base, embed=embed, scale=scale, beta0_config=beta0, fitted=tuple(fitted))


# ------------------------------------------------------------------------------------------
# The NLP


@dataclass(frozen=True, eq=False)
class _IdentifyNlp:
    solver: ca.Function
    jacobians: ca.Function  # (x, q) -> (G_theta, R_w, R_e, R_theta) for the covariance (G_w: see condensed)
    residuals: ca.Function  # (x, q) -> (fitted speeds as measured, with the tooth errors; model speeds; whitened r)
    layout: VectorLayout  # of q
    colloc: PeriodicCollocation
    n_w: int
    n_theta: int
    n_e: int

    def parameters(self, data: TraceData, sigma: float, tooth_error: float, pmap: _ParameterMap,
                   scale: np.ndarray, offset: np.ndarray, mesh: np.ndarray) -> np.ndarray:
        """The NLP parameters ``q``: the data and their weights, the map into p, the scaling and the mesh."""
        return self.layout.pack(mean=data.mean, weights=np.sqrt(data.count) / sigma, tooth_error=tooth_error,
                                base=pmap.base, embed=pmap.embed.ravel(order="F"), theta_scale=pmap.scale,
                                scale=scale, offset=offset, mesh=mesh)


@dataclass(frozen=True, eq=False)
class _FitStart:
    """A start of the fit: the NLP's unknowns on a mesh with their scaling, and what it fits
    (``key``: the parameters not fitted, the trace's structure, the tooth-error flag)."""

    x: np.ndarray
    mesh: np.ndarray
    scale: np.ndarray
    offset: np.ndarray
    key: tuple


def _identify_nlp(solver: periodic.SteadySolver, n_p: int, n_theta: int, data: TraceData, mesh: np.ndarray,
                  teeth: bool, crank: bool, tdc: tuple[int, float] | None = None) -> _IdentifyNlp:
    """The identification NLP for one steady solver, trace structure and mesh (built once, kept on
    the solver); ``crank``: the trace's angles are throw 1's (a flexible orbit); ``tdc``: the
    entry of theta that is the fitted TDC offset and its start [deg], at which the data's angles
    are the model's."""
    key = ("identify", n_p, n_theta, data.structure, mesh.tobytes(), teeth, crank, tdc)
    if key not in solver.cache:
        solver.cache[key] = _build_identify_nlp(solver, n_p, n_theta, data, mesh, teeth, crank, tdc)
    return solver.cache[key]


def _build_identify_nlp(solver: periodic.SteadySolver, n_p: int, n_theta: int, data: TraceData, mesh: np.ndarray,
                        teeth: bool, crank: bool, tdc: tuple[int, float] | None) -> _IdentifyNlp:
    colloc = solver.colloc
    ny, n_w = colloc.ny, colloc.n_unknowns
    n_cls = data.start.size
    fns = colloc.nlp_functions(n_p)
    layout = VectorLayout("identify_parameters", (
        ("mean", n_cls), ("weights", n_cls), ("tooth_error", 1), ("base", n_p), ("embed", n_p * n_theta),
        ("theta_scale", n_theta), ("scale", ny), ("offset", ny), ("mesh", colloc.intervals + 1)))
    q, part = layout.symbols()
    mean, weights, tooth_error, base, embed, theta_scale = (part.mean, part.weights, part.tooth_error, part.base,
                                                            part.embed, part.theta_scale)
    scale, offset, mesh_sym = part.scale, part.offset, part.mesh
    n_e = data.n_edges if teeth else 0
    w = ca.MX.sym("w", n_w)
    theta_s = ca.MX.sym("theta", n_theta)
    e_s = ca.MX.sym("e", n_e)
    x = ca.vertcat(w, theta_s, e_s)
    p = base + ca.mtimes(ca.reshape(embed, n_p, n_theta), theta_scale * theta_s)
    g = fns["g"](w, ca.vertcat(p, scale, offset, mesh_sym))  # collocation residual
    speed_index = np.arange(colloc.intervals * (colloc.degree + 1)) * ny + (ny - 1)
    omega_nodes = offset[ny - 1] + scale[ny - 1] * w[speed_index.tolist()]
    # predicted mean speed of every interval: step / time, time by quadrature of 1/omega
    if crank or tdc is not None:  # the trace's angles are throw 1's, or shifted by the fitted TDC offset
        n_nodes = speed_index.size
        y_nodes = ca.repmat(offset.T, n_nodes, 1) + ca.reshape(w, ny, n_nodes).T * ca.repmat(scale.T, n_nodes, 1)
        shift = 0.0 if tdc is None else np.radians(1.0) * (theta_scale[tdc[0]] * theta_s[tdc[0]] - tdc[1])
        dt, passage_speed = passage_intervals(colloc.scheme, mesh, data, y_nodes, crank=crank, shift=shift)
    else:
        qm, wm = time_matrices(colloc.scheme, mesh, data.start, data.start + data.step)
        dt = ca.mtimes(ca.sparsify(ca.DM(wm)), 1.0 / ca.mtimes(ca.sparsify(ca.DM(qm)), omega_nodes))
    predicted = ca.DM(data.step) / dt
    if data.instantaneous and (crank or tdc is not None):  # the speed at the passage of the row's angle
        predicted = passage_speed
    elif data.instantaneous:  # the speed at the row's angle
        predicted = ca.mtimes(ca.sparsify(ca.DM(_evaluation_matrix(colloc.scheme, mesh, data.start + data.step))), omega_nodes)
    if teeth:
        start_sel = ca.sparsify(ca.DM(np.eye(n_e)[data.edge_start]))
        end_sel = ca.sparsify(ca.DM(np.eye(n_e)[data.edge_end]))
        distortion = tooth_error * ca.mtimes(end_sel - start_sel, e_s) / ca.DM(data.step)
        fitted = predicted * (1 - distortion)  # what the sensor shows of the predicted speed
        r = ca.vertcat(weights * (mean - fitted), e_s)
    else:
        fitted = predicted
        r = weights * (mean - fitted)
    objective = 0.5 * ca.sumsqr(r)
    jr = ca.jacobian(r, x)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_w)
    hessian = ca.Function("hess_lag", [x, q, lam_f, lam_g], [ca.triu(lam_f * ca.mtimes(jr.T, jr))],
                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    opts = {
        "print_time": False, "hess_lag": hessian,
        "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-11, "ipopt.acceptable_tol": 1e-6, "ipopt.acceptable_iter": 2,
        "ipopt.max_iter": 200, "ipopt.mumps_pivot_order": 5, "ipopt.nlp_scaling_method": "none",  # METIS: AMD fills in the dense theta columns
        "ipopt.mu_init": 1e-6, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8,  # started near the solution
    }
    # the exact collocation Jacobian in w from the mapped interval function (as in the steady
    # solver: AD through the map is slow), and the few columns in theta by forward AD
    p_nlp = ca.vertcat(p, scale, offset, mesh_sym)
    _, g_w = fns["jac_g"](w, p_nlp)
    g_theta = ca.mtimes(colloc.parameter_jacobian(n_p)(w, p_nlp), ca.reshape(embed, n_p, n_theta) * ca.repmat(theta_scale.T, n_p, 1))
    opts["jac_g"] = ca.Function("jac_g", [x, q], [g, ca.horzcat(g_w, g_theta, ca.MX(n_w, n_e))],
                                ["x", "p"], ["g", "jac_g_x"])
    solver_nlp = ca.nlpsol("identify", "ipopt", {"x": x, "p": q, "f": objective, "g": g}, opts)
    jac = ca.Function("jacobians", [x, q], [g_theta, ca.jacobian(r, w),
                                            ca.jacobian(r, e_s) if teeth else ca.MX(r.size1(), 0), ca.jacobian(r, theta_s)])
    res = ca.Function("residuals", [x, q], [fitted, predicted, r])
    return _IdentifyNlp(solver=solver_nlp, jacobians=jac, residuals=res, layout=layout, colloc=colloc, n_w=n_w,
                        n_theta=n_theta, n_e=n_e)


def _evaluation_matrix(scheme, mesh: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """E (m, K (d + 1)): node values of a collocated state -> its values at ``angles`` [rad] (modulo the period)."""
    mesh = np.asarray(mesh, dtype=float)
    width = scheme.degree + 1
    s = mesh[0] + np.mod(np.asarray(angles, dtype=float) - mesh[0], mesh[-1] - mesh[0])
    k = np.clip(np.searchsorted(mesh, s, side="right") - 1, 0, mesh.size - 2)
    basis = scheme.interpolation((s - mesh[k]) / (mesh[k + 1] - mesh[k]))  # (d + 1, m)
    e = np.zeros((s.size, (mesh.size - 1) * width))
    e[np.arange(s.size)[:, None], k[:, None] * width + np.arange(width)[None, :]] = basis.T
    return e


def _fresh_start(model: EngineModel, solver: periodic.SteadySolver, pmap: _ParameterMap, data: TraceData,
                 teeth: bool, key: tuple) -> _FitStart:
    """Nearly healthy cylinders and the load torque that gives the
    measured mean speed by the energy balance (Eq. 19), with its steady state and mesh."""
    theta0 = pmap.theta(0.02, _balancing_load(model, pmap, data, 0.02))
    start = periodic.steady_state(model, parameters=dict(zip(model.parameter_names, pmap.parameters(theta0))),
                                  on_failure="ignore")
    if not start.converged:
        raise ConvergenceError(f"identify: no steady state to start the fit from ({start.status})", None)
    mesh = np.asarray(start.mesh)
    scale, offset = solver.scaling(start.node_values)
    w0, _ = solver.scaled(start.node_values, pmap.parameters(theta0), mesh, scale, offset)
    x0 = np.concatenate([w0, theta0 / pmap.scale, np.zeros(data.n_edges if teeth else 0)])
    return _FitStart(x=x0, mesh=mesh, scale=scale, offset=offset, key=key)


def _balancing_load(model: EngineModel, pmap: _ParameterMap, data: TraceData, misfire: float) -> float:
    """beta0 [N m] at which the energy balance (Eq. 19) gives the trace's mean speed with every
    cylinder at ``misfire``: mean drive = beta0 + linear * w + quadratic * w^2."""
    omega = float(np.sum(data.count * data.step) / np.sum(data.count * data.step / data.mean))  # angle / time
    p = pmap.parameters(pmap.theta(misfire, 0.0))
    return model.energy_balance(p).balancing_constant(omega)


def _reduced_jacobian(nlp: _IdentifyNlp, x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian of the whitened residuals in (scaled theta, tooth errors) with the collocation
    unknowns eliminated (dw/dtheta on the constraint manifold, solved with the condensed
    collocation Jacobian, :mod:`.condensation`), and dw/dtheta."""
    g_t, r_w, r_e, r_t = nlp.jacobians(x, q)
    part = nlp.layout.unpack(q)
    theta = part.theta_scale * x[nlp.n_w:nlp.n_w + nlp.n_theta]
    p = part.base + part.embed.reshape(part.base.size, nlp.n_theta, order="F") @ theta
    system = nlp.colloc.evaluate_system(x[:nlp.n_w], p, part.scale, part.offset, part.mesh)
    factors = Condensation(system.j_res, system.j_end, nlp.colloc.ny).border()
    dw = -np.column_stack([factors.solve(column) for column in np.asarray(ca.densify(g_t)).T])
    j_theta = np.asarray(ca.mtimes(r_w, ca.DM(dw)) + r_t)  # r_t: the TDC offset's direct effect
    j = np.hstack([j_theta, np.asarray(ca.DM(r_e).full())]) if nlp.n_e else j_theta
    return j, np.asarray(dw)


def _covariance(nlp: _IdentifyNlp, x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton covariance of the scaled theta (the inverse of the Fisher information,
    the tooth errors marginalized) and which entries of theta it leaves undetermined."""
    j, _ = _reduced_jacobian(nlp, x, q)
    info = j.T @ j
    t = nlp.n_theta
    schur = info[:t, :t]
    if nlp.n_e:  # the tooth errors' block is positive definite (their prior)
        schur = schur - info[:t, t:] @ np.linalg.solve(info[t:, t:], info[t:, :t])
    return information_inverse(schur)


def information_inverse(info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of a Fisher information matrix where it exists, and the undetermined entries.

    The matrix is scaled to unit diagonal (a correlation-like matrix) and decomposed; its
    eigenvectors whose eigenvalues lie below ``SINGULAR`` times the largest are combinations the
    data do not see, and an entry with a weight above 1e-6 in them is undetermined: its
    variance is ``inf`` and its row and column ``nan``. The others get the pseudo-inverse.
    """
    d = np.sqrt(np.maximum(np.diag(info), 0.0))
    unit = np.where(d > 0, d, 1.0)
    lam, v = np.linalg.eigh(info / np.outer(unit, unit))
    null = lam <= SINGULAR * max(lam.max(), 0.0)
    undetermined = (d == 0) | (np.sum(v[:, null] ** 2, axis=1) > 1e-6)
    keep = ~null
    cov = (v[:, keep] / lam[keep]) @ v[:, keep].T / np.outer(unit, unit)
    cov[undetermined, :] = np.nan
    cov[:, undetermined] = np.nan
    cov[undetermined, undetermined] = np.inf
    return cov, undetermined


def _linearized_start(nlp: _IdentifyNlp, x0: np.ndarray, q: np.ndarray, lower: np.ndarray,
                      upper: np.ndarray) -> np.ndarray:
    """One Gauss–Newton step of the reduced problem from ``x0`` (theta kept 1e-3 inside its
    bounds), the collocation unknowns moved along dw/dtheta: a start close to the optimum, so
    that IPOPT needs few iterations."""
    r = np.asarray(nlp.residuals(x0, q)[2]).ravel()
    j, dw = _reduced_jacobian(nlp, x0, q)
    step = np.linalg.lstsq(j, -r, rcond=None)[0]
    theta = x0[nlp.n_w:nlp.n_w + nlp.n_theta] + step[:nlp.n_theta]
    theta = np.clip(theta, lower + 1e-3, upper - 1e-3)
    d_theta = theta - x0[nlp.n_w:nlp.n_w + nlp.n_theta]
    return np.concatenate([x0[:nlp.n_w] + dw @ d_theta, theta, x0[nlp.n_w + nlp.n_theta:] + step[nlp.n_theta:]])


# ------------------------------------------------------------------------------------------
# API


#: A converged fit whose cycle-mean residuals exceed the noise between cycles by more than this
#: factor (the square root of chi^2 per degree of freedom) is reported as not converged.
MAX_NOISE_RATIO = 10.0


@single_threaded
def identify_misfire(
    config: Config | EngineModel,
    trace: Trace,
    *,
    parameters: dict[str, float] | None = None,
    tooth_error_deg: float = DEFAULT_TOOTH_ERROR_DEG,
    noise_std: float | None = None,
    guess: MisfireEstimate | None = None,
    location: str | None = None,
    fit: Sequence[str] = (),
    on_failure: str = "raise",
) -> MisfireEstimate:
    """Fit the misfire level of every cylinder and the constant load torque to a speed trace.

    A trace of unknown phase (``trace.phase_known`` false: which revolution holds cylinder 1's
    firing is not known, e.g. decoded without a cam signal) is fitted as given and shifted by
    360 deg; the better fit (smaller residual RMS) is kept and a warning gives both residuals,
    their ratio and, when they fit alike, the cylinders whose levels may be swapped.

    Parameters
    ----------
    config
        Validated config or built model: p_eff and every other parameter are taken from it
        (its misfire levels and load torque only start the fit).
    trace
        A validated :class:`enginedyn.io.traces.Trace` of the flywheel speed; its ``speed_kind``
        says whether a row is the mean speed since the previous row (default) or the speed at
        the row's angle (``instantaneous``: an encoder, no tooth errors fitted).
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (no rebuild).
    tooth_error_deg
        Standard deviation of the crank-wheel edge positions [deg] (0: an ideal wheel or encoder).
    noise_std
        Speed noise standard deviation [rad/s]; default: estimated from the scatter between
        cycles (needs two or more cycles), else from the residuals.
    guess
        A previous estimate of this model on a trace of the same layout (edges, tooth-error
        setting): its solution starts the fit (a few iterations instead of a steady solve and a
        full fit); ignored when it does not match. Default: a fresh start.
    location
        Where the wheel sits: ``"flywheel"`` (the trace's angles are the load angle psi) or
        ``"crank"`` (throw 1: its angle theta_1 = psi + z_1, Eq. 4, so the fit compares the
        passage times of theta_1 of its orbit; twists up to 0.2 rad). The same for a rigid
        engine. Default: the config's ``sensor.location``, else flywheel.
    fit
        Further parameters estimated jointly, by dotted key (``model.parameter_names``, e.g.
        ``load.flywheel_inertia``, or the wheel's ``sensor.tdc_offset_deg`` [deg], which moves the
        trace's angles against the model's), each ``KEY`` (start at the config's value) or ``KEY=VALUE``
        (start there), kept inside the config schema's bounds; in the result's ``fitted`` with
        their 95 % intervals, or value ``None`` and a warning when the trace does not determine them.
    on_failure
        When IPOPT does not converge: ``"raise"`` :class:`ConvergenceError` (with ``.result``),
        ``"warn"`` or ``"ignore"``, then return the estimate marked ``converged=False``.

    Returns
    -------
    MisfireEstimate
        Levels, 95 % intervals, load torque [N m], fitted parameters, residual RMS [rad/s], warnings.
    """
    check_failure_policy(on_failure)
    model = config if isinstance(config, EngineModel) else build_model(config)
    if parameters:
        model = replace(model, p0=model.parameters(parameters))
    location = sensor_location(model, location)
    if isinstance(fit, str):
        fit = [fit]
    fitted = tuple(fit_keys(model, fit, reserved=reserved_keys(model, model.p0))) if fit else ()
    if getattr(trace, "phase_known", True):
        result = _fit(model, trace, tooth_error_deg, noise_std, guess, location, fitted)
    else:
        result = _fit_either_phase(model, trace, tooth_error_deg, noise_std, guess, location, fitted)
    if not result.converged:
        reason = result.status if result.status.startswith("self-check") else \
            f"IPOPT {result.status} after {result.iterations} iterations"
        return apply_failure_policy(result, on_failure, f"identify: {reason}")
    return result


def sensor_location(model: EngineModel, location: str | None) -> str:
    """``location`` if given, else the config's ``sensor.location``, else ``"flywheel"`` (checked)."""
    if location is None:
        sensor = model.config.sensor
        location = sensor.location if sensor is not None else "flywheel"
    if location not in ("crank", "flywheel"):
        raise InputError(f"location: expected crank or flywheel, got {location!r}")
    return location


def _fit_either_phase(model: EngineModel, trace: Trace, tooth_error_deg: float, noise_std: float | None,
                      guess: MisfireEstimate | None, location: str,
                      fitted: tuple[FitKey, ...]) -> MisfireEstimate:
    """The better of the fits of ``trace`` as given and shifted by 360 deg, with a warning on both."""
    import dataclasses

    fits = []
    for shift in (0.0, 360.0):
        shifted = dataclasses.replace(trace, crank_angle_deg=trace.crank_angle_deg + shift, phase_known=True)
        fits.append((shift, _fit(model, shifted, tooth_error_deg, noise_std, guess, location, fitted)))
    fits.sort(key=lambda f: (not f[1].converged, f[1].residual_rms))
    (shift, best), (_, other) = fits
    ratio = other.residual_rms / best.residual_rms if best.residual_rms > 0 else math.inf
    note = (f"phase unknown: both phases fitted; kept cylinder 1 firing in the {'second' if shift else 'first'} "
            f"revolution of the trace (crank angle + {shift:g} deg): residual RMS {best.residual_rms:.4g} vs "
            f"{other.residual_rms:.4g} rad/s, ratio {ratio:.3g}")
    if ratio < 1.2:
        note += "; the phases fit nearly alike, the result is doubtful (give the cam channel to decode)"
        phi = np.degrees(np.asarray(model.config.firing_angles)) % CYCLE_DEG
        pairs = [(i + 1, j + 1) for i in range(phi.size) for j in range(i + 1, phi.size)
                 if abs((phi[j] - phi[i]) % CYCLE_DEG - 360.0) < 1e-6]
        if pairs:
            note += (": cylinders that fire 360 deg apart (" + ", ".join(f"{a} and {b}" for a, b in pairs)
                     + ") look alike in the speed, so their levels may be swapped")
    return dataclasses.replace(best, warnings=[*best.warnings, note])


def _fit(model: EngineModel, trace: Trace, tooth_error_deg: float, noise_std: float | None,
         guess: MisfireEstimate | None, location: str, free: tuple[FitKey, ...] = ()) -> MisfireEstimate:
    """The fit of :func:`identify_misfire` to a trace of known phase (converged or not)."""
    t0 = time.perf_counter()
    if tooth_error_deg < 0:
        raise InputError(f"tooth_error_deg: must not be negative, got {tooth_error_deg}")
    n = model.cylinders
    p = model.parameters()
    pmap = parameter_map(model, p, free)  # the further parameters fitted
    data = TraceData.from_trace(_model_angles(trace, model, p, free))
    tdc = tdc_entry(n, free)
    solver = periodic.steady_solver(model)
    teeth = tooth_error_deg > 0 and not data.instantaneous  # instantaneous samples: an encoder, no tooth steps
    crank = location == "crank" and model.kind == "flexible"  # a rigid crankshaft has one angle
    start_key = (solver.colloc.n_unknowns, pmap.base.tobytes(), pmap.embed.tobytes(), data.structure, teeth, crank)
    n_theta = pmap.scale.size
    theta_lower, theta_upper = pmap.bounds()
    sigma0 = noise_std if noise_std is not None else data.sigma
    provisional = sigma0 is None  # one cycle: the noise from the residuals of a first fit
    tooth = math.radians(tooth_error_deg)

    def fit(start: _FitStart):
        x0, mesh, scale, offset = start.x, start.mesh, start.scale, start.offset
        nlp = _identify_nlp(solver, p.size, n_theta, data, mesh, teeth, crank, tdc)
        lbx = np.concatenate([np.full(nlp.n_w, -np.inf), theta_lower, np.full(nlp.n_e, -np.inf)])
        ubx = np.concatenate([np.full(nlp.n_w, np.inf), theta_upper, np.full(nlp.n_e, np.inf)])

        def solve(sigma_value: float, x_start: np.ndarray):
            q = nlp.parameters(data, sigma_value, tooth, pmap, scale, offset, mesh)
            x_start = _linearized_start(nlp, x_start, q, theta_lower, theta_upper)
            sol = nlp.solver(x0=x_start, p=q, lbg=0, ubg=0, lbx=lbx, ubx=ubx)
            return q, np.asarray(sol["x"]).ravel(), dict(nlp.solver.stats())

        sigma = 1e-3 * float(np.mean(data.mean)) if provisional else sigma0
        q, x, stats = solve(sigma, x0)
        if provisional:
            fitted = np.asarray(nlp.residuals(x, q)[0]).ravel()
            sigma = float(np.sqrt(np.sum(data.count * (data.mean - fitted) ** 2) / max(data.start.size - nlp.n_theta, 1)))
            q, x, stats = solve(sigma, x)
        return nlp, q, x, stats, sigma, start

    # a guess of this config and trace layout: start from its solution, a point on the
    # collocation manifold on the same mesh; if that fails, or without one, from a fresh start
    previous = getattr(guess, "fit_solution", None)
    matches = isinstance(previous, _FitStart) and previous.key == start_key
    nlp, q, x, stats, sigma, start = fit(previous) if matches else (None,) * 6
    if stats is None or not stats["success"]:
        nlp, q, x, stats, sigma, start = fit(_fresh_start(model, solver, pmap, data, teeth, start_key))
    fitted, predicted, _ = (np.asarray(v).ravel() for v in nlp.residuals(x, q))
    theta_s = x[nlp.n_w:nlp.n_w + nlp.n_theta]
    theta = theta_s * pmap.scale
    cov, undetermined = _covariance(nlp, x, q)
    cov = cov * np.outer(pmap.scale, pmap.scale)
    std = np.sqrt(np.diag(cov))
    low, high = theta - Z95 * std, theta + Z95 * std
    misfire_ci = [[float(max(lo, 0.0)), float(min(hi, 1.0))] for lo, hi in zip(low[:n], high[:n])]
    misfit = float(np.sum(data.count * (data.mean - fitted) ** 2))  # of the cycle means; the rows add their scatter
    residual_rms = float(np.sqrt((misfit + data.scatter) / data.rows))
    warnings = []
    names = [f"operating_point.misfire.{j + 1}" for j in range(n)] + ["load_torque"] + [f.key for f in pmap.fitted]
    if np.any(undetermined):
        warnings.append("the trace cannot determine " + ", ".join(np.asarray(names)[undetermined])
                        + ": the information matrix is singular in them (they trade off against each other); "
                        "fix some of them (fewer --fit keys)")
    wide = [j + 1 for j in range(n) if misfire_ci[j][1] - misfire_ci[j][0] > WIDE_INTERVAL]
    if wide:
        warnings.append(f"the data cannot tell the misfire levels apart: the 95 % intervals of cylinder(s) "
                        f"{', '.join(map(str, wide))} are wider than {WIDE_INTERVAL} (speed ripple too small against the noise)")
    estimates = _fitted_entries(model, pmap, theta, low, high, undetermined, warnings)
    if theta[n] < 0:
        warnings.append(f"the fitted load torque is negative ({theta[n]:.3g} N m): the trace does not look like this "
                        "config's operating point (p_eff, load); check the config")
    converged = bool(stats["success"])
    status = str(stats["return_status"])
    if not provisional:  # the fit against the noise: chi^2 per degree of freedom ~ 1 if the model fits
        chi = math.sqrt(misfit / sigma**2 / max(data.start.size - nlp.n_theta, 1))
        if chi > MAX_NOISE_RATIO:  # self-check: no fit of this model explains the trace (nor IPOPT's last iterate)
            stopped = "" if converged else f" (IPOPT {status} after {stats['iter_count']} iterations)"
            converged = False
            status = (f"self-check failed: the cycle-mean residuals are {chi:.3g}x what the noise between cycles "
                      f"explains (at most {MAX_NOISE_RATIO:g}x): the model does not fit the trace{stopped}")
        elif chi > 2.0:
            warnings.append(f"the cycle-mean residuals are {chi:.1f}x what the noise between cycles explains: "
                            "the model does not fit the trace (tooth errors larger than assumed, or the wrong config?)")
    if converged and crank:
        z1 = start.offset[0] + start.scale[0] * x[:nlp.n_w].reshape(-1, solver.colloc.ny)[:, 0]
        twist = float(np.max(np.abs(z1)))
        moved = 0.0 if tdc is None else abs(math.radians(theta[tdc[0]] - tdc[1]))
        if twist + moved >= TWIST_WINDOW:
            converged, status = False, (f"the fitted twist of throw 1 reaches {twist:.3g} rad (and the TDC offset moved "
                                        f"{moved:.3g} rad), beyond the {TWIST_WINDOW} rad a crank-location fit covers")
    result = MisfireEstimate(
        misfire=[float(v) for v in theta[:n]],
        misfire_ci95=misfire_ci,
        load_torque=float(theta[n]),
        load_torque_ci95=[float(low[n]), float(high[n])],
        covariance=cov.tolist(),
        residual_rms=residual_rms,
        noise_std=float(sigma),
        converged=converged,
        status=status,
        iterations=int(stats["iter_count"]),
        distinguishable=not wide,
        warnings=warnings,
        fitted=estimates,
        cycles=trace.cycles,
        rows=data.rows,
        config_name=model.config.name,
        source=trace.source,
        location=location,
        fit_angle_deg=np.degrees(data.start + data.step),
        fit_measured=data.mean,
        fit_predicted=fitted,
        fit_model=predicted,
        solve_time=time.perf_counter() - t0,
        fit_solution=_FitStart(x=x, mesh=start.mesh, scale=start.scale, offset=start.offset, key=start_key)
        if converged else None,
    )
    return result


def tdc_entry(cylinders: int, fitted: Sequence[FitKey]) -> tuple[int, float] | None:
    """The entry of theta (levels, beta0, fitted keys) of a fitted TDC offset and its start [deg], or None."""
    for c, f in enumerate(fitted):
        if f.key == TDC_OFFSET_KEY:
            return cylinders + 1 + c, f.start
    return None


def _model_angles(trace: Trace, model: EngineModel, p: np.ndarray, fitted: Sequence[FitKey]) -> Trace:
    """The trace with its angles the model's at the start of a fitted TDC offset (as given without one)."""
    shift = tdc_start_shift(model, p, fitted)
    return replace(trace, crank_angle_deg=trace.crank_angle_deg + shift) if shift else trace


def _fitted_entries(model: EngineModel, pmap: _ParameterMap, theta: np.ndarray, low: np.ndarray, high: np.ndarray,
                    undetermined: np.ndarray, warnings: list[str]) -> dict[str, dict]:
    """``{key: {"value", "ci95"}}`` of the fitted keys (``None`` where undetermined); warns of an
    estimate on its bound and of fitted values that make an invalid config."""
    out: dict[str, dict] = {}
    valid: dict[str, float] = {}
    offset = model.cylinders + 1
    for c, f in enumerate(pmap.fitted):
        i = offset + c
        if undetermined[i]:
            out[f.key] = {"value": None, "ci95": None}
            continue
        value = float(theta[i])
        out[f.key] = {"value": value, "ci95": [float(max(low[i], f.lower)), float(min(high[i], f.upper))]}
        valid[f.key] = value
        if high[i] - low[i] > (2 * f.undetermined_above(value) if f.key == TDC_OFFSET_KEY else abs(value)):
            warnings.append(f"{f.key}: the trace hardly determines it: its 95 % interval is wider than its value")
        if any(math.isfinite(b) and abs(value - b) <= 1e-6 * f.scale for b in (f.lower, f.upper)):
            warnings.append(f"{f.key}: the estimate {value:.6g} lies on its bound; its interval is not reliable")
    if valid:
        try:
            model.config.with_overrides(valid)
        except ConfigError as exc:
            warnings.append(f"the fitted values make an invalid config: {exc}")
    return out


@single_threaded
def cramer_rao_bound(config: Config | EngineModel, trace: Trace, misfire, load_torque: float, *,
                     noise_std: float, tooth_error_deg: float = DEFAULT_TOOTH_ERROR_DEG,
                     location: str | None = None, fit: dict[str, float] | None = None) -> np.ndarray:
    """Cramér–Rao bound: the covariance of (m_1..m_N, beta0, fitted keys) at the true values for
    the trace's sampling (its intervals and counts), white noise ``noise_std`` [rad/s] and tooth
    errors [deg], the wheel at ``location`` (as in :func:`identify_misfire`); ``fit`` {dotted
    key: true value [SI]} adds parameters estimated with them. Entries the data do not determine
    are ``inf`` on the diagonal (``nan`` off it)."""
    model = config if isinstance(config, EngineModel) else build_model(config)
    crank = sensor_location(model, location) == "crank" and model.kind == "flexible"
    fit = dict(fit or {})
    tdc_true = fit.pop(TDC_OFFSET_KEY, None)  # a measurement parameter: its truth is the fit's start
    p = model.parameters(fit)
    specs = list(fit) + ([f"{TDC_OFFSET_KEY}={tdc_true}"] if tdc_true is not None else [])
    keys = fit_keys(model, specs, p, reserved=reserved_keys(model, p))
    pmap = parameter_map(model, p, keys)
    data = TraceData.from_trace(_model_angles(trace, model, p, keys))
    solver = periodic.steady_solver(model)
    theta = pmap.theta(misfire, load_torque)
    truth = periodic.steady_state(model, parameters=dict(zip(model.parameter_names, pmap.parameters(theta))))
    mesh = np.asarray(truth.mesh)
    scale, offset = solver.scaling(truth.node_values)
    w, _ = solver.scaled(truth.node_values, pmap.parameters(theta), mesh, scale, offset)
    nlp = _identify_nlp(solver, p.size, theta.size, data, mesh, tooth_error_deg > 0, crank, tdc_entry(model.cylinders, keys))
    q = nlp.parameters(data, noise_std, math.radians(tooth_error_deg), pmap, scale, offset, mesh)
    x = np.concatenate([w, theta / pmap.scale, np.zeros(nlp.n_e)])
    return _covariance(nlp, x, q)[0] * np.outer(pmap.scale, pmap.scale)
