"""Step control of the continuation: the bend of a step and the arclength to a fold ahead, on
points whose geometry is known in closed form."""

import numpy as np
import pytest

from tests.unit.test_special_points import _orbit


def _line_points(values, orbits=None):
    """Branch points whose unknowns are x times a constant vector, at u: in the arclength metric
    (tracked entries averaged, plus u) the plane (x, u) is Euclidean."""
    import casadi as ca

    from enginedyn.solvers.branch_tracer import Point
    from enginedyn.solvers.collocation import PeriodicCollocation

    s, y_ref, y_dev, p = ca.SX.sym("s"), ca.SX.sym("y_ref", 2), ca.SX.sym("y_dev", 2), ca.SX.sym("p")
    colloc = PeriodicCollocation(ode=ca.Function("ode", [s, y_ref, y_dev, p], [y_dev, 1.0]), intervals=8, degree=4)
    mesh = np.linspace(0.0, 4 * np.pi, 9)
    ones = np.ones(colloc.n_unknowns)
    orbits = orbits or [None] * len(values)
    return [Point(w=x * ones, u=u, mesh=mesh, orbit=o, colloc=colloc) for (x, u), o in zip(values, orbits)], ones


def test_bend_of_a_step_along_an_arc_and_onto_a_crossing_branch():
    """Along a circular arc the secant b -> c makes half the arc's angle with the tangent at c; a
    point on a branch that crosses at 60 degrees, close to the predictor, bends by tan 60."""
    from enginedyn.solvers.branch_tracer import bend

    phi = 0.3
    (b, c), ones = _line_points([(0.0, 0.0), (np.sin(phi), 1.0 - np.cos(phi))])
    assert bend(b, c, (np.cos(phi) * ones, np.sin(phi))) == pytest.approx(np.tan(phi / 2), rel=1e-12)
    (b, c), ones = _line_points([(0.0, 0.0), (0.1, 0.02)])  # move 0.2 off a straight predictor along x
    crossing = (np.cos(np.pi / 3) * ones, np.sin(np.pi / 3))  # that branch's tangent at c
    theta = np.arctan2(0.02, 0.1)
    assert bend(b, c, crossing) == pytest.approx(np.tan(np.pi / 3 - theta), rel=1e-12)
    assert bend(b, c, crossing) > 1.0


def test_fold_ahead_from_the_multiplier_that_approaches_plus_one():
    """The real multiplier nearest +1 moving towards it: the arclength to its crossing by linear
    extrapolation; moving away, crossed already, or only complex multipliers: no fold ahead."""
    from enginedyn.solvers.branch_tracer import fold_ahead

    def pair(mu_b, mu_c):
        (b, c), _ = _line_points([(0.0, 0.0), (0.03, 0.04)], [_orbit(*mu_b), _orbit(*mu_c)])  # 0.05 apart
        return fold_ahead(b, c)

    assert pair((1.012, 0.5, 0.9 + 0.3j, 0.9 - 0.3j), (1.004, 0.5, 0.9 + 0.3j, 0.9 - 0.3j)) == pytest.approx(0.025)
    assert pair((0.99, -1.2), (0.996, -1.1)) == pytest.approx(0.05 * 0.004 / 0.006)  # from below, as well
    assert pair((1.004, 0.5), (1.012, 0.5)) == np.inf  # moving away
    assert pair((1.004, 0.5), (0.998, 0.5)) == np.inf  # crossed within the step
    assert pair((0.9 + 0.3j, 0.9 - 0.3j), (0.95 + 0.3j, 0.95 - 0.3j)) == np.inf
