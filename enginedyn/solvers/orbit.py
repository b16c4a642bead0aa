"""A periodic orbit as piecewise polynomials in the load angle: profiles, extrema, resampling,
the time between angles, and where throw 1's angle passes given angles.

Every solver that works on a steady state (the steady solve itself, continuation,
identification, sensitivities, the sensor model) reads the orbit through this module. An
orbit's collocation polynomials are given by a :class:`~.collocation.GaussLegendre` scheme,
a mesh ``(K + 1,)`` [rad] and node values ``(K, d + 1, ny)``; the last orbit state is the speed
that advances the angle (load/flywheel, or the crank of the rigid model) [rad/s].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np

from ..errors import ConvergenceError, InputError
from ..physics.cycle import CYCLE
from .collocation import GaussLegendre, interpolate_nodes, node_angles

EXTREMA_SAMPLES = 64  # per interval, the dense sampling that finds the candidate peaks
TIME_GAUSS_POINTS = 6  # per piece of an interval: 1/omega is smooth there, this is exact to rounding
CRANK_NEWTON_STEPS = 30  # at most, for throw 1's passage angles (quadratic convergence: some 5 do)
CRANK_ANGLE_TOLERANCE = 1e-13  # of those, relative to the largest angle (and 4 pi)


@dataclass(frozen=True)
class WarmStart:
    """What a steady solve needs to start from a known orbit: its polynomials.

    ``mesh`` (K + 1,) [rad], ``node_values`` (K, d + 1, ny), ``degree`` d. A
    :class:`~enginedyn.results.PeriodicOrbit` serves as one too; this is the part a checkpoint
    keeps.
    """

    mesh: np.ndarray
    node_values: np.ndarray
    degree: int


class Profile:
    """An orbit state as a function of the load angle: a guess, or a solution on a mesh."""

    def __init__(self, at: Callable[[np.ndarray], np.ndarray],
                 state_at: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None):
        self.at = at  # s (m,) [rad] -> y (m, ny)
        self.state_at = state_at  # (j (m,), s (m,)) -> y[i, j[i]] (m,), when it has a cheaper way than ``at``

    @classmethod
    def constant(cls, y: np.ndarray) -> "Profile":
        return cls(lambda s: np.broadcast_to(y, (np.size(s), y.size)))

    @classmethod
    def sampled(cls, s_grid: np.ndarray, y_grid: np.ndarray) -> "Profile":
        """Linear interpolation of samples ``y_grid`` (m, ny) at increasing angles ``s_grid`` in [0, 4 pi)."""
        return cls(lambda s: np.column_stack(
            [np.interp(np.mod(s, CYCLE), s_grid, y_grid[:, i], period=CYCLE) for i in range(y_grid.shape[1])]))

    @classmethod
    def collocated(cls, scheme: GaussLegendre, y_nodes: np.ndarray, mesh: np.ndarray) -> "Profile":
        """The collocation polynomials through ``y_nodes`` (K (d + 1) ny, or (K, d + 1, ny)) on ``mesh``."""
        values = np.asarray(y_nodes, dtype=float).reshape(np.size(mesh) - 1, scheme.degree + 1, -1)
        return cls(lambda s: interpolate_nodes(scheme, values, mesh, s),
                   lambda j, s: interpolate_nodes(scheme, values, mesh, s, states=j))

    def twists(self, j: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Orbit state ``j[i]`` at the angle ``s[i]`` [rad], for arrays ``j`` and ``s`` of one
        length (the mesh placement reads the twists)."""
        s, j = np.asarray(s, dtype=float), np.asarray(j, dtype=int)
        if self.state_at is not None:
            return self.state_at(j, s)
        return self.at(s)[np.arange(s.size), j]


def resampled(scheme: GaussLegendre, w: np.ndarray, mesh: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Unknowns (or a direction in them) on ``mesh``, as the same polynomials sampled at the nodes
    of ``target`` (interpolation is linear and keeps constants, so it commutes with the scaling)."""
    if target is mesh or np.array_equal(target, mesh):
        return w
    values = np.asarray(w, dtype=float).reshape(np.size(mesh) - 1, scheme.degree + 1, -1)
    return interpolate_nodes(scheme, values, mesh, node_angles(scheme, target).ravel()).ravel()


def cycle_difference(orbit, samples: int = 4096) -> float:
    """max |omega(s + 4 pi) - omega(s)| [rad/s] of the speed that advances the angle, over the
    first cycle of an orbit (PeriodicOrbit or :class:`WarmStart`) of several cycles, on its
    collocation polynomials at ``samples`` angles: 0 on a period-1 orbit repeated."""
    scheme, mesh = GaussLegendre(int(orbit.degree)), np.asarray(orbit.mesh, dtype=float)
    speed = np.asarray(orbit.node_values)[:, :, -1:]
    s = mesh[0] + np.arange(samples) * (CYCLE / samples)
    later, first = (interpolate_nodes(scheme, speed, mesh, x) for x in (s + CYCLE, s))
    return float(np.max(np.abs(later - first)))


# ------------------------------------------------------------------------------------------
# Time between angles


def time_matrices(scheme: GaussLegendre, mesh: np.ndarray, starts: np.ndarray, ends: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The time between angles on an orbit, as matrices: ``dt = W @ (1 / (Q @ v))``.

    ``v`` are the node values (K (d + 1)) of the speed that advances the angle [rad/s]; the
    integral of ``1/v`` over each ``[starts_i, ends_i]`` [rad] (any values, ``0 <= ends - starts
    < 4 pi``, taken modulo the period onto the mesh window) is split at the mesh boundaries and
    done by Gauss quadrature on the interval polynomials. Returns ``Q`` (n_q, K (d + 1)) and
    ``W`` (n_intervals, n_q), dense, built without a loop over the intervals.
    """
    mesh = np.asarray(mesh, dtype=float)
    starts, ends = np.asarray(starts, dtype=float).ravel(), np.asarray(ends, dtype=float).ravel()
    k_n, width = mesh.size - 1, scheme.degree + 1
    period = mesh[-1] - mesh[0]
    lo = mesh[0] + np.mod(starts - mesh[0], period)
    hi = lo + (ends - starts)
    doubled = np.concatenate([mesh[:-1], mesh + period])  # two periods: a span may wrap past the end
    k_lo = np.clip(np.searchsorted(doubled, lo, side="right") - 1, 0, 2 * k_n - 1)
    k_hi = np.clip(np.searchsorted(doubled, hi, side="left") - 1, k_lo, 2 * k_n - 1)
    counts = k_hi - k_lo + 1
    span = np.repeat(np.arange(starts.size), counts)
    k = k_lo[span] + np.arange(span.size) - np.repeat(np.cumsum(counts) - counts, counts)
    x0, x1 = np.maximum(lo[span], doubled[k]), np.minimum(hi[span], doubled[k + 1])
    keep = x1 > x0
    span, k, x0, x1 = span[keep], k[keep], x0[keep], x1[keep]
    gx, gw = np.polynomial.legendre.leggauss(TIME_GAUSS_POINTS)
    s = x0[:, None] + (x1 - x0)[:, None] * (gx[None, :] + 1) / 2
    tau = (s - doubled[k, None]) / (doubled[k + 1] - doubled[k])[:, None]
    basis = scheme.interpolation(tau.ravel()).T  # (n_q, d + 1)
    n_q = basis.shape[0]
    rows = np.arange(n_q)
    columns = (np.repeat(k % k_n, TIME_GAUSS_POINTS) * width)[:, None] + np.arange(width)[None, :]
    q = np.zeros((n_q, k_n * width))
    q[rows[:, None], columns] = basis
    w = np.zeros((starts.size, n_q))
    w[np.repeat(span, TIME_GAUSS_POINTS), rows] = ((x1 - x0)[:, None] / 2 * gw[None, :]).ravel()
    return q, w


def speed_nodes(orbit) -> np.ndarray:
    """Node values (K (d + 1)) of the speed that advances the orbit's angle [rad/s]."""
    return np.asarray(orbit.node_values)[:, :, -1].ravel()


def time_between(orbit, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Time [s] the orbit (a PeriodicOrbit or :class:`WarmStart`) takes from each angle in
    ``starts`` to the one in ``ends`` [rad]."""
    q, w = time_matrices(GaussLegendre(int(orbit.degree)), np.asarray(orbit.mesh), starts, ends)
    return w @ (1.0 / (q @ speed_nodes(orbit)))


def passage_times(orbit, angles: np.ndarray, location: str = "flywheel") -> np.ndarray:
    """Times [s] at which the orbit passes ``angles`` [rad, increasing], from the first: t[0] = 0;
    the angles of the load/flywheel, or with ``location`` ``"crank"`` those of throw 1 (:func:`load_angles`)."""
    psi = load_angles(orbit, angles, location)
    return np.concatenate([[0.0], np.cumsum(time_between(orbit, psi[:-1], psi[1:]))])


def load_angles(orbit, angles: np.ndarray, location: str = "flywheel") -> np.ndarray:
    """The load angles psi [rad] at which the angle a sensor at ``location`` reads passes ``angles`` [rad].

    ``"flywheel"``, or any location on a rigid orbit: the angles themselves. ``"crank"`` on a
    flexible orbit: the roots of ``theta_1(psi) = psi + z_1(psi) = angle`` (Eq. 4: throw 1's angle,
    ``z_1`` the orbit's first state) by Newton's method on the collocation polynomials, to rounding.
    """
    theta = np.asarray(angles, dtype=float)
    if location not in ("crank", "flywheel"):
        raise InputError(f"location: expected crank or flywheel, got {location!r}")
    values = np.asarray(orbit.node_values)
    if location == "flywheel" or values.shape[-1] == 1:
        return theta
    scheme, mesh = GaussLegendre(int(orbit.degree)), np.asarray(orbit.mesh)
    z1 = values[:, :, :1]
    psi = theta - interpolate_nodes(scheme, z1, mesh, theta)[:, 0]
    tol = CRANK_ANGLE_TOLERANCE * max(float(np.max(np.abs(theta), initial=0.0)), CYCLE)
    for _ in range(CRANK_NEWTON_STEPS):
        slope = 1.0 + interpolate_nodes(scheme, z1, mesh, psi, derivative=1)[:, 0]  # d theta_1 / d psi
        if np.any(slope <= 0):
            raise InputError("location crank: throw 1 turns back on this orbit; its angle has no single passage time")
        step = (psi + interpolate_nodes(scheme, z1, mesh, psi)[:, 0] - theta) / slope
        psi = psi - step
        if np.max(np.abs(step), initial=0.0) <= tol:
            return psi
    raise ConvergenceError(f"location crank: Newton's method for throw 1's passage did not converge in "
                           f"{CRANK_NEWTON_STEPS} steps (last step {np.max(np.abs(step)):.3g} rad)", None)


@lru_cache(maxsize=16)
def _time_basis(scheme: GaussLegendre, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
    """The collocation basis (d + 1, m g) at the Gauss points of :data:`TIME_GAUSS_POINTS` on each
    of ``m = per_interval`` uniform pieces of an interval, and the rule's weights (g,) on [-1, 1]."""
    gx, gw = np.polynomial.legendre.leggauss(TIME_GAUSS_POINTS)
    local = ((np.arange(per_interval)[:, None] + (gx[None, :] + 1) / 2) / per_interval).ravel()  # (m g,)
    basis = scheme.interpolation(local)
    basis.flags.writeable = gw.flags.writeable = False
    return basis, gw


def cumulative_time(scheme: GaussLegendre, speed: np.ndarray, mesh: np.ndarray, per_interval: int) -> np.ndarray:
    """t(s) [s] at ``per_interval`` uniform points per interval and the end (the samples of
    :func:`~.collocation.sample_nodes`), for the speed's node values ``speed`` (K, d + 1): the
    Gauss rule of :func:`time_matrices` on every piece, whose points sit at the same local
    coordinates in every interval (one basis for all)."""
    mesh = np.asarray(mesh, dtype=float)
    basis, gw = _time_basis(scheme, per_interval)
    inverse = 1.0 / (np.asarray(speed, dtype=float) @ basis)  # (K, m g)
    pieces = inverse.reshape(-1, per_interval, TIME_GAUSS_POINTS) @ gw * (np.diff(mesh) / (2 * per_interval))[:, None]
    return np.concatenate([[0.0], np.cumsum(pieces)])


# ------------------------------------------------------------------------------------------
# Extrema on the collocation polynomials


def extremes(scheme: GaussLegendre, *states: np.ndarray) -> list[tuple[float, float]]:
    """(min, max) over the cycle of each orbit state (node values (K, d + 1)): the best peaks of
    :func:`extrema`, all refined at once."""
    return [(float(low), float(high)) for low, high in stack_extremes(scheme, *(np.asarray(s)[None] for s in states))[0]]


def stack_extremes(scheme: GaussLegendre, *states: np.ndarray) -> np.ndarray:
    """:func:`extremes` of P orbits at once: each state's node values (P, K, d + 1); (P, states,
    2) of (min, max), the peaks of all refined together."""
    n_o = states[0].shape[0]
    basis = scheme.uniform_interpolation(EXTREMA_SAMPLES)
    cases = [(np.asarray(nodes, dtype=float), sign) for nodes in states for sign in (-1.0, 1.0)]
    starts = [_peak_starts(sign * (nodes @ basis)) for nodes, sign in cases]
    values, _ = _refine_peaks(scheme, np.concatenate([sign * nodes[o, k] for (nodes, sign), (o, k, _) in zip(cases, starts)]),
                              np.concatenate([tau for _, _, tau in starts]))
    owner = np.concatenate([c * n_o + o for c, (o, _, _) in enumerate(starts)])  # case-major
    best = np.full(len(cases) * n_o, -np.inf)
    np.maximum.at(best, owner, values)
    signs = np.array([sign for _, sign in cases])[:, None]
    return (signs * best.reshape(len(cases), n_o)).reshape(len(states), 2, n_o).transpose(2, 0, 1)


def _peak_starts(dense: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Starts (orbit, interval, tau) of the peak refinement for the samples ``dense`` (P, K, m)
    of one state of P orbits (signed: peaks are maxima): every local maximum within 1 % of the
    range of its orbit's best; one on an interval start also from the end of the interval
    before (it may belong to that peak), after all the others."""
    n_o, k_n, m = dense.shape
    flat = dense.reshape(n_o, -1)
    top = flat.max(axis=1, keepdims=True)
    spread = top - flat.min(axis=1, keepdims=True)
    ring = np.concatenate([flat[:, -1:], flat, flat[:, :1]], axis=1)  # periodic neighbours
    peaks = (flat >= ring[:, :-2]) & (flat >= ring[:, 2:]) & (flat >= top - 0.01 * spread)
    o, index = np.nonzero(peaks)
    k, i = np.divmod(index, m)
    wrap = i == 0
    return (np.concatenate([o, o[wrap]]), np.concatenate([k, (k[wrap] - 1) % k_n]),
            np.concatenate([i / m, np.ones(np.count_nonzero(wrap))]))


def extrema(scheme: GaussLegendre, nodes: np.ndarray, sign: float, tie: float = 1e-9) -> list[tuple[float, int, float]]:
    """Global maximum (``sign`` = 1) or minimum (-1) of one orbit state on its collocation polynomials.

    ``nodes`` (K, d + 1) are the state's node values. The candidates of a dense sampling (64
    points per interval) are refined by Newton's method on the interval polynomial, so the
    extreme is exact to rounding. Every peak within ``tie`` (relative) of the best is returned
    (a symmetric engine has several equal ones), best first, as ``(value, k, tau)``: the
    value, the interval and the local coordinate in [0, 1].
    """
    k_n = nodes.shape[0]
    dense = sign * (nodes @ scheme.uniform_interpolation(EXTREMA_SAMPLES))  # (K, m): interval starts only
    spread = dense.max() - dense.min()
    _, starts_k, starts_tau = _peak_starts(dense[None])
    values, taus = _refine_peaks(scheme, sign * nodes[starts_k], starts_tau)
    # a peak refined from an interval start and from the end of the interval before: the higher
    # (the first on a tie)
    n_peaks = int(np.count_nonzero(starts_tau < 1.0))  # the starts from the interval ends come last
    wrap = np.flatnonzero(starts_tau[:n_peaks] == 0.0)
    best = np.arange(n_peaks)
    higher = values[n_peaks:] > values[wrap]
    best[wrap[higher]] = n_peaks + np.flatnonzero(higher)
    found = [(float(values[b]), float(taus[b]), int(starts_k[b])) for b in best]
    found.sort(key=lambda r: -r[0])
    best = found[0][0]
    tol = tie * max(abs(best), spread, 1e-300)
    out: list[tuple[float, int, float]] = []
    for value, tau, k in found:
        if best - value > tol:
            break
        position = k + tau
        if all(min(abs(position - (kk + tt)), k_n - abs(position - (kk + tt))) > 1e-6 for _, kk, tt in out):
            out.append((sign * value, k, tau))
    return out


def _refine_peaks(scheme: GaussLegendre, values: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(value, tau)`` of the maxima of the interval polynomials through ``values`` (n, d + 1)
    near ``tau`` (n,): Newton's method on each, clipped to [0, 1], all at once."""
    # (n, d + 1), highest power first; row by row, as one vector-matrix product each, so that
    # the coefficients (and the order of tied peaks) do not depend on how many are refined
    poly = np.array([v @ scheme.monomial for v in values]).reshape(len(values), -1)
    degree = poly.shape[1] - 1
    d1 = poly[:, :-1] * np.arange(degree, 0, -1)
    d2 = d1[:, :-1] * np.arange(degree - 1, 0, -1)
    tau = np.array(tau, dtype=float)
    active = np.ones(tau.size, dtype=bool)
    for _ in range(20):
        slope, curvature = _horner(d1, tau), _horner(d2, tau)
        active &= ~(curvature >= 0)  # not concave: a corner peak on a boundary, or flat; keep the sample
        if not active.any():
            break
        step = np.zeros_like(tau)
        step[active] = -slope[active] / curvature[active]
        tau[active] = np.clip(tau[active] + step[active], 0.0, 1.0)
        active &= ~((np.abs(step) < 1e-14) | (tau == 0.0) | (tau == 1.0))
    return _horner(poly, tau), tau


def _horner(coefficients: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise ``polyval``: the polynomials (n, m) (highest power first) at ``x`` (n,)."""
    y = np.zeros_like(x)
    for c in coefficients.T:
        y = y * x + c
    return y
