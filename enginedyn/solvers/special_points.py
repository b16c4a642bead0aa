"""Special points of a branch: folds, branch points, period doubling, Neimark–Sacker, the stall,
a closed loop.

Folds are located at the turn of the parameter (its extremum by parabolic interpolation along
the branch); branch points (a real multiplier through +1 where the parameter does not turn),
period doubling and Neimark–Sacker by a change in the number of Floquet
multipliers outside the unit circle, located by bracketed regula falsi on a test function; the
stall where the minimum speed reaches zero; a closed loop where the branch comes back onto
itself.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..results import PeriodicOrbit, SpecialPoint
from .branch_system import tracked
from .branch_tracer import Point, Tracer, distance, secant
from .orbit import resampled

LOCATE_TOL = 1e-6  # relative accuracy of the parameter at a special point
MAX_LOCATE_STEPS = 20
RETURNS_TO_CLOSE = 3  # successive points on earlier segments that make a closed loop (a narrow
# S-curve brings one or two points of its third strand next to its first)


def revisited(points: list[dict], skip: int = 6) -> int | None:
    """Index of an earlier branch point whose segment the newest point lies on, travelling the same
    way (a closed branch, which continuation would go round forever); None if there is none.

    Compared in (value, mean speed, twist_max, speed_min), each scaled by its range on the branch:
    the newest point within a tenth of its own step of an old segment counts as a return.
    """
    if len(points) < skip + 3:
        return None
    f = np.array([[p["value"], p["mean_speed"], p["twist_max"], p["speed_min"]] for p in points])
    span = np.ptp(f, axis=0)
    f = f / np.where(span > 0, span, 1.0)
    new, last = f[-1], f[-2]
    step = new - last
    size = float(np.linalg.norm(step))
    if size == 0:
        return None
    a, b = f[:-skip - 1], f[1:-skip]
    seg = b - a
    length2 = np.einsum("ij,ij->i", seg, seg)
    t = np.clip(np.einsum("ij,ij->i", new - a, seg) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * seg - new, axis=1)
    cos = np.einsum("ij,j->i", seg, step) / (np.sqrt(length2) * size + 1e-300)
    hits = np.flatnonzero((dist < 0.1 * size) & (cos > 0.9))
    return int(hits[0]) if hits.size else None


def stall_value(points: list[dict]) -> float:
    """The parameter at which the minimum speed within the cycle reaches zero, beyond the last
    branch point: the kinetic energy at the slowest angle, ∝ speed_min², is smooth in the
    parameter there (speed_min itself goes as a square root), so a parabola through its last
    three values is extrapolated to its root nearest the last point."""
    values = np.array([p["value"] for p in points[-3:]])
    energy = np.array([p["speed_min"] for p in points[-3:]]) ** 2
    if values.size < 3 or np.ptp(values) == 0:
        return float(values[-1])
    roots = np.roots(np.polyfit(values - values[-1], energy, 2))
    roots = roots[np.isreal(roots)].real
    if roots.size == 0:
        return float(values[-1])
    step = abs(values[-1] - values[-2])
    root = roots[np.argmin(np.abs(roots))]
    # only a root just beyond the last point, the way the branch was going
    if abs(root) <= 10 * step and root * (values[-1] - values[-2]) >= 0:
        return float(values[-1] + root)
    return float(values[-1])


def closed_loop(points: list[dict]) -> int | None:
    """Index of the earlier point the branch has come back to, if each of its last
    ``RETURNS_TO_CLOSE`` points lies on an earlier segment (:func:`revisited`); None otherwise."""
    hit = None
    for k in range(RETURNS_TO_CLOSE):  # newest first: most points are no return at all
        hit = revisited(points[:len(points) - k])
        if hit is None:
            return None
    return hit


def unstable(orbit: PeriodicOrbit) -> int:
    return int(np.sum(np.abs(orbit.floquet_multipliers) > 1.0))


def crossing(a: PeriodicOrbit, b: PeriodicOrbit) -> tuple[str, Callable[[PeriodicOrbit], float]]:
    """Type of the stability change between two orbits and its test function, negative on the
    stable side: |mu| - 1 of the crossing pair (Neimark–Sacker), -det(I + M) for a period
    doubling, -det(I - M) for a real multiplier through +1."""
    mult = np.asarray(b.floquet_multipliers if unstable(b) > unstable(a) else a.floquet_multipliers)
    outside = mult[np.abs(mult) > 1.0] if np.any(np.abs(mult) > 1.0) else mult
    mu = outside[np.argmin(np.abs(np.abs(outside) - 1.0))]
    if abs(mu.imag) > 1e-6 * abs(mu):
        kind = "neimark_sacker"
    elif mu.real < 0:
        kind = "period_doubling"
    else:
        kind = "fold"

    def test(orbit: PeriodicOrbit) -> float:
        m = np.asarray(orbit.floquet_multipliers)
        if kind == "period_doubling":
            # -det(I + monodromy): changes sign exactly where a real multiplier passes -1 (negative
            # before, as |mu| - 1), and stays continuous where that multiplier is half of a complex
            # pair on the other side (a pair meets on the negative axis before one passes -1)
            return float(-np.real(np.prod(1.0 + m)))
        if kind == "fold":
            # -det(I - monodromy), likewise: continuous where another real multiplier lies nearer +1
            # than the crossing one on one side (the speed mode at 0.9992 beside a pair at a
            # branch point of the doubled orbit)
            return float(-np.real(np.prod(1.0 - m)))
        cands = m[np.abs(m.imag) > 1e-6 * np.abs(m)]
        if cands.size == 0:
            return float("nan")
        return float(np.abs(cands[np.argmin(np.abs(np.abs(cands) - 1.0))]) - 1.0)

    return kind, test


def codimension_two_tests(critical: float) -> dict[str, Callable[[np.ndarray], float]]:
    """Test functions of the codimension-two points on a curve of folds (``critical`` +1) or of
    period doublings (-1), of the multipliers ``m`` of a curve point, each changing sign there:
    fold_flip where another real multiplier passes the opposite of ``critical`` (-det(I + M) on a
    fold curve, -det(I - M) on a period-doubling curve, where the critical factor stays 2), and
    on a period-doubling curve resonance_1_2 where a second multiplier reaches -1 (the product
    of 1 + mu over the others: continuous where a complex pair meets at -1 and splits on the
    real axis)."""
    def others(m: np.ndarray) -> np.ndarray:
        return np.delete(m, np.argmin(np.abs(m - critical)))

    tests = {"fold_flip": lambda m: float(-np.real(np.prod(1.0 + critical * np.asarray(m))))}
    if critical < 0:
        tests["resonance_1_2"] = lambda m: float(np.real(np.prod(1.0 + others(np.asarray(m)))))
    return tests


def locate_crossing(tracer: Tracer, b: Point, c: Point, tangent) -> tuple[SpecialPoint, Point]:
    """Root of the crossing's test function along the step from b to c: regula falsi with the
    Illinois modification in the offset s of the arclength hyperplane (b at 0, c at its step),
    keeping the root bracketed (a test function can be far from linear across the step). Returns
    the special point and the branch point it was located at."""
    kind, test = crossing(b.orbit, c.orbit)
    track = tracked(c.colloc)
    s_c = float((c.w - b.w_on(c.mesh))[track] @ resampled(c.colloc.scheme, tangent[0], b.mesh, c.mesh)[track]) / track.size \
        + (c.u - b.u) * tangent[1]
    (s_lo, f_lo), (s_hi, f_hi) = (0.0, test(b.orbit)), (s_c, test(c.orbit))
    best, side = c, 0
    for _ in range(MAX_LOCATE_STEPS):
        if not (math.isfinite(f_lo) and math.isfinite(f_hi)) or f_lo * f_hi > 0 or f_lo == f_hi:
            break
        s = s_hi - f_hi * (s_hi - s_lo) / (f_hi - f_lo)
        result = tracer.step(b, tangent, s)
        if result is None:
            break
        point = result[0]
        f = test(point.orbit)
        previous, best = best.u, point
        if not math.isfinite(f):
            break
        if f * f_lo > 0:  # replaces the b side; halve the other end's value if it stays twice
            s_lo, f_lo = s, f
            f_hi = f_hi / 2 if side == -1 else f_hi
            side = -1
        else:
            s_hi, f_hi = s, f
            f_lo = f_lo / 2 if side == 1 else f_lo
            side = 1
        if f == 0 or abs(tracer.value(point.u) - tracer.value(previous)) <= LOCATE_TOL * max(abs(tracer.value(point.u)), 1e-300):
            break
    return SpecialPoint(kind, tracer.value(best.u), best.orbit.mean_speed,
                        f"multipliers {', '.join(f'{m:.6g}' for m in best.orbit.floquet_multipliers[:3])}"), best


def is_branch_point(tracer: Tracer, a: Point, b: Point, c: Point) -> bool:
    """Whether the real multiplier that passes +1 between b and c does so at a branch point: the
    parameter component of the exact tangent (oriented along the branch, regular at a fold) keeps
    its sign from b to c, so u does not turn there (at a fold it changes sign where the
    multiplier passes +1)."""
    t_b = tracer.tangent(b, along=secant(a, b))
    t_c = tracer.tangent(c, along=secant(b, c))
    return t_b[1] * t_c[1] > 0


def locate_fold(tracer: Tracer, a: Point, b: Point, c: Point) -> tuple[SpecialPoint, Point]:
    """The extremum of the parameter along the branch near b (:func:`locate_turn`, new points by
    arclength steps from b along the secant a -> b): the fold and the branch point it was located at."""
    tangent = secant(a, b)

    def step(s: float) -> Point | None:
        result = tracer.step(b, tangent, s) if s != 0.0 else (b,)
        return None if result is None else result[0]

    best = locate_turn([(-distance(a, b), a), (0.0, b), (distance(b, c), c)], step, lambda q: q.u, tracer.value)
    return SpecialPoint("fold", tracer.value(best.u), best.orbit.mean_speed,
                        f"largest multiplier {np.max(np.abs(best.orbit.floquet_multipliers)):.6g}"), best


def locate_turn(pts: list, step: Callable, coordinate: Callable, value: Callable):
    """The point where ``coordinate`` (a scaled parameter) of a curve's points turns: parabolic
    interpolation of it in the arclength sigma through three points ``pts`` [(sigma, point)],
    new points by ``step(sigma)`` (None: failed), until ``value(coordinate)`` settles to
    ``LOCATE_TOL`` relative. Returns the last point found (the middle one if none)."""
    best = sorted(pts, key=lambda q: q[0])[1][1]
    for _ in range(MAX_LOCATE_STEPS):
        (s0, p0), (s1, p1), (s2, p2) = sorted(pts, key=lambda q: q[0])
        u0, u1, u2 = coordinate(p0), coordinate(p1), coordinate(p2)
        denom = (s0 - s1) * (s0 - s2) * (s1 - s2)
        if denom == 0:
            break
        a2 = (s2 * (u1 - u0) + s1 * (u0 - u2) + s0 * (u2 - u1)) / denom
        a1 = (s2 ** 2 * (u0 - u1) + s1 ** 2 * (u2 - u0) + s0 ** 2 * (u1 - u2)) / denom
        if a2 == 0:
            break
        s_star = -a1 / (2 * a2)
        if not s0 < s_star < s2:
            s_star = s1
        point = step(s_star)
        if point is None:
            break
        change = abs(value(coordinate(point)) - value(coordinate(best)))
        best = point
        # keep the three points closest to the new one
        pts = sorted(pts + [(s_star, point)], key=lambda q: abs(q[0] - s_star))[:3]
        if change <= LOCATE_TOL * max(abs(value(coordinate(point))), 1e-300):
            break
    return best
