"""Error control of a branch's mesh (docs/continuation.md, "Error control").

A branch point's discretization error is estimated as a steady state's is
(:mod:`.mesh_error`): its largest relative difference to the same point on twice the intervals,
times 2^(d+1) / (2^(d+1) - 1). The point on the other mesh size is the same point of the run
remeshed (:meth:`.branch_tracer.Tracer.remeshed`): its polynomials sampled on the other mesh and
corrected in the arclength hyperplane through them, normal to the branch, which stays regular at
a fold, where the point may not exist at a fixed parameter on the other mesh.

:class:`BranchMesh` checks the estimate at a point and changes the run's interval count: doubled
until it holds (while a doubling at least halves it: not below the rounding floor), or halved
once when the estimate predicted on half the intervals (2^(d+1) times larger) is below half the
tolerance and the estimate found there holds. The run's last points are remeshed onto the new
count, each in the hyperplane normal to its own tangent, with the run's scaling kept, so
secants, distances and the arclength metric (a mean over the tracked states, not a sum) compare
them as before.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConfigError
from .branch_tracer import Point, Tracer, secant
from .mesh_error import MAX_INTERVALS, error_of_coarse, orbit_difference
from .orbit import resampled

#: Branch points between two checks of the estimate (besides the first point and every special point).
CHECK_EVERY = 10
#: The count is halved when the estimate predicted there is below the tolerance over this.
COARSEN_MARGIN = 2.0


def tangent_on(tangent: tuple[np.ndarray, float], point: Point, mesh: np.ndarray) -> tuple[np.ndarray, float]:
    """A direction given on ``point``'s mesh, sampled on ``mesh`` (of the same or another size)."""
    return resampled(point.colloc.scheme, tangent[0], point.mesh, mesh), tangent[1]


def tangents(tracer: Tracer, points: list[Point]) -> list[tuple[np.ndarray, float]]:
    """The branch's exact tangent at each of consecutive ``points`` (oriented along the secants),
    each on its point's mesh; for a lone point the parameter direction (the parameter held)."""
    if len(points) == 1:
        return [(np.zeros_like(points[0].w), 1.0)]
    found = []
    for i, p in enumerate(points):
        q, r = (points[0], points[1]) if i == 0 else (points[i - 1], p)
        found.append(tracer.tangent(p, along=tangent_on(secant(q, r), r, p.mesh), condensed=p.condensed))
    return found


@dataclass
class BranchMesh:
    """The error control of one run: ``tolerance`` (relative, as :func:`.mesh_error.orbit_difference`)."""

    tolerance: float
    every: int = CHECK_EVERY

    def estimate(self, tracer: Tracer, point: Point, tangent: tuple[np.ndarray, float]
                 ) -> tuple[float, Point] | None:
        """(the estimate at ``point``, the point on twice the intervals in the hyperplane normal
        to ``tangent``, given on ``point``'s mesh), or None when that correction fails."""
        fine = tracer.on_intervals(2 * tracer.intervals).remeshed(point, tangent)
        if fine is None:
            return None
        return error_of_coarse(orbit_difference(point.orbit, fine.orbit), int(point.orbit.degree)), fine

    def refine(self, tracer: Tracer, points: list[Point], newest: Point | None = None) -> list[Point] | None:
        """Consecutive ``points`` of the run remeshed onto twice its intervals, the run switched to
        them (``newest``: the last point there already); None, the run unchanged, beyond 4096
        intervals or when a correction fails."""
        return self._moved(tracer, points, 2 * tracer.intervals, newest)

    def settle(self, tracer: Tracer, points: list[Point]) -> tuple[list[Point], float | None]:
        """The run's consecutive last ``points`` on the interval count whose estimate at the last
        one holds, and that estimate (None when it could not be formed), the run switched to
        that count; the last point's orbit carries it in ``discretization_error``. Refined until
        the estimate holds (while possible: up to 4096 intervals, and while a refinement at least
        halves it: not below the collocation's rounding floor), or coarsened by half when the
        estimate predicted there (2^(d+1) times larger) is below half the tolerance and the one
        found there holds."""
        found = self.estimate(tracer, points[-1], tangents(tracer, points)[-1])
        if found is None:
            return points, None
        error, fine = found
        degree = int(points[-1].orbit.degree)
        if error <= self.tolerance:
            if tracer.intervals % 2 == 0 and error * 2.0 ** (degree + 1) * COARSEN_MARGIN <= self.tolerance:
                intervals = tracer.intervals
                try:
                    moved = self._moved(tracer, points, intervals // 2)
                except ConfigError:  # fewer intervals than kink-to-kink segments
                    moved = None
                if moved is not None:
                    coarse_error = error_of_coarse(orbit_difference(moved[-1].orbit, points[-1].orbit), degree)
                    if coarse_error <= self.tolerance:
                        return _with_error(moved, coarse_error), coarse_error
                    tracer.set_intervals(intervals)
            return _with_error(points, error), error
        while error > self.tolerance:
            intervals = tracer.intervals
            moved = self.refine(tracer, points, newest=fine)
            if moved is None:
                break
            found = self.estimate(tracer, moved[-1], tangents(tracer, moved)[-1])
            if found is None or found[0] > error / 2:
                # not halved by the refinement: the estimate is at the rounding floor of the
                # collocation (or unknown); the coarser mesh is as good
                tracer.set_intervals(intervals)
                break
            points, (error, fine) = moved, found
        return _with_error(points, error), error

    def _moved(self, tracer: Tracer, points: list[Point], intervals: int, newest: Point | None = None
               ) -> list[Point] | None:
        """``points`` remeshed onto ``intervals``, each in the hyperplane normal to the branch there,
        the run switched to that count; None, the run unchanged, when that is beyond 4096 or a
        correction fails."""
        if intervals > MAX_INTERVALS:
            return None
        other = tracer.on_intervals(intervals)
        directions = tangents(tracer, points)
        moved = [other.remeshed(p, t) for p, t in zip(points[:-1], directions)]
        moved.append(newest if newest is not None else other.remeshed(points[-1], directions[-1]))
        if any(p is None for p in moved):
            return None
        tracer.set_intervals(intervals)
        return moved


def _with_error(points: list[Point], error: float) -> list[Point]:
    """``points`` with the last one's orbit carrying ``error`` in ``discretization_error``."""
    last = points[-1]
    return points[:-1] + [replace(last, orbit=replace(last.orbit, discretization_error=error))]
