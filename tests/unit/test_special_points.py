"""Classification of stability changes between two branch points by their multipliers."""

import numpy as np
import pytest

from enginedyn.results import PeriodicOrbit
from enginedyn.solvers.continuation import _crossing, _unstable


def _orbit(*multipliers):
    return PeriodicOrbit(converged=True, mean_speed=1.0, period=1.0, speed_min=1.0, speed_max=1.0,
                         cyclic_irregularity=0.0, twist_max=0.0, stable=False,
                         floquet_multipliers=np.array(multipliers, dtype=complex))


@pytest.mark.parametrize("before, after, kind, value_after", [
    ((0.99, 0.5), (1.02, 0.5), "fold", 0.02),
    ((-0.98, 0.3), (-1.03, 0.3), "period_doubling", (1.03 - 1) * 1.3),  # -det(I + M)
    ((-0.98 + 0.05j, -0.98 - 0.05j, 0.3), (-1.03, -0.94, 0.3), "period_doubling", (1.03 - 1) * (1 - 0.94) * 1.3),
    ((0.6 + 0.79j, 0.6 - 0.79j, 0.2), (0.6 + 0.81j, 0.6 - 0.81j, 0.2), "neimark_sacker", abs(0.6 + 0.81j) - 1),
])
def test_crossing_type_and_test_function(before, after, kind, value_after):
    a, b = _orbit(*before), _orbit(*after)
    assert _unstable(a) == 0 and _unstable(b) >= 1
    found, test = _crossing(a, b)
    assert found == kind
    assert test(b) == pytest.approx(value_after, abs=1e-12)
    assert test(a) < 0 < test(b)  # the secant iteration brackets the crossing


def test_a_closed_branch_is_recognized_when_it_comes_round_again():
    """Points round a circle in (value, mean speed): the first point of the second lap lies on
    the first lap's segment; an S-shaped branch (folds, no return) never does."""
    from enginedyn.solvers.continuation import _revisited

    def points(curve):
        return [{"value": v, "mean_speed": w, "twist_max": 0.0, "speed_min": w} for v, w in curve]

    angles = np.linspace(0.0, 2.6 * np.pi, 60)
    circle = points(zip(np.cos(angles), np.sin(angles)))
    first_return = next(n for n in range(3, 61) if _revisited(circle[:n]) is not None)
    assert 2 * np.pi < angles[first_return - 1] < 2 * np.pi + 0.3
    s = np.linspace(-2.0, 2.0, 80)
    s_curve = points(zip(s**3 - 2 * s, s))
    assert all(_revisited(s_curve[:n]) is None for n in range(3, 81))


def test_points_on_two_meshes_are_compared_as_functions():
    """A cubic in the angle (degree 4 collocation represents it exactly) sampled on one mesh and
    resampled onto another mesh, whose intervals are reordered against it as where a kink passes
    a regular boundary: the resampled node values are the cubic at the new nodes, and the
    arclength distance of the two samplings of one function is zero (index by index it is not)."""
    import casadi as ca

    from enginedyn.solvers.collocation import PeriodicCollocation
    from enginedyn.solvers.continuation import _distance, _Point, _resampled

    s, y_ref, y_dev, p = ca.SX.sym("s"), ca.SX.sym("y_ref", 2), ca.SX.sym("y_dev", 2), ca.SX.sym("p")
    ode = ca.Function("ode", [s, y_ref, y_dev, p], [y_dev, 1.0])
    colloc = PeriodicCollocation(ode=ode, intervals=8, degree=4)
    mesh_a = np.linspace(0.0, 4 * np.pi, 9)
    mesh_b = mesh_a.copy()
    mesh_b[3] = mesh_a[2] + 0.1 * (mesh_a[3] - mesh_a[2])  # a boundary moved far across its interval
    mesh_b += 0.003  # and the whole mesh shifted, as the first kink moves
    cubic = lambda x: np.column_stack([0.3 + 0.01 * x ** 3 - 0.2 * x, 1.0 - 0.05 * x ** 2])
    w_a = cubic(colloc.nodes(mesh_a).ravel()).ravel()
    w_b_exact = cubic(colloc.nodes(mesh_b).ravel()).ravel()
    w_b = _resampled(colloc, w_a, mesh_a, mesh_b)
    # the cubic is not periodic: compare away from the wrap (the last interval of b reaches past 4 pi)
    inside = colloc.nodes(mesh_b).ravel() < 4 * np.pi
    assert np.max(np.abs((w_b - w_b_exact).reshape(-1, 2)[inside])) < 1e-12
    a = _Point(w=w_a, u=0.5, mesh=mesh_a, orbit=None, colloc=colloc)
    b = _Point(w=w_b, u=0.5, mesh=mesh_b, orbit=None, colloc=colloc)
    assert _distance(a, b) < 1e-12
    index_by_index = np.sqrt(np.mean((w_b - w_a) ** 2))
    assert index_by_index > 1e-2
