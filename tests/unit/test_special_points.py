"""Classification of stability changes between two branch points by their multipliers."""

import numpy as np
import pytest

from enginedyn.results import PeriodicOrbit
from enginedyn.solvers.special_points import crossing, unstable


def _orbit(*multipliers):
    return PeriodicOrbit(converged=True, mean_speed=1.0, period=1.0, speed_min=1.0, speed_max=1.0,
                         cyclic_irregularity=0.0, twist_max=0.0, stable=False,
                         floquet_multipliers=np.array(multipliers, dtype=complex))


@pytest.mark.parametrize("before, after, kind, value_after", [
    ((0.99, 0.5), (1.02, 0.5), "fold", (1.02 - 1) * (1 - 0.5)),  # -det(I - M)
    # another real multiplier nearer +1 on one side (a branch point of a doubled orbit)
    ((0.9992, 0.995, 0.3), (0.9992, 1.005, 0.3), "fold", (1 - 0.9992) * (1.005 - 1) * (1 - 0.3)),
    ((-0.98, 0.3), (-1.03, 0.3), "period_doubling", (1.03 - 1) * 1.3),  # -det(I + M)
    ((-0.98 + 0.05j, -0.98 - 0.05j, 0.3), (-1.03, -0.94, 0.3), "period_doubling", (1.03 - 1) * (1 - 0.94) * 1.3),
    ((0.6 + 0.79j, 0.6 - 0.79j, 0.2), (0.6 + 0.81j, 0.6 - 0.81j, 0.2), "neimark_sacker", abs(0.6 + 0.81j) - 1),
])
def test_crossing_type_and_test_function(before, after, kind, value_after):
    a, b = _orbit(*before), _orbit(*after)
    assert unstable(a) == 0 and unstable(b) >= 1
    found, test = crossing(a, b)
    assert found == kind
    assert test(b) == pytest.approx(value_after, abs=1e-12)
    assert test(a) < 0 < test(b)  # the secant iteration brackets the crossing


def test_a_closed_branch_is_recognized_when_it_comes_round_again():
    """Points round a circle in (value, mean speed): the first point of the second lap lies on
    the first lap's segment; an S-shaped branch (folds, no return) never does."""
    from enginedyn.solvers.special_points import revisited

    def points(curve):
        return [{"value": v, "mean_speed": w, "twist_max": 0.0, "speed_min": w} for v, w in curve]

    angles = np.linspace(0.0, 2.6 * np.pi, 60)
    circle = points(zip(np.cos(angles), np.sin(angles)))
    first_return = next(n for n in range(3, 61) if revisited(circle[:n]) is not None)
    assert 2 * np.pi < angles[first_return - 1] < 2 * np.pi + 0.3
    s = np.linspace(-2.0, 2.0, 80)
    s_curve = points(zip(s**3 - 2 * s, s))
    assert all(revisited(s_curve[:n]) is None for n in range(3, 81))


def test_points_on_two_meshes_are_compared_as_functions():
    """A cubic in the angle (degree 4 collocation represents it exactly) sampled on one mesh and
    resampled onto another mesh, whose intervals are reordered against it as where a kink passes
    a regular boundary: the resampled node values are the cubic at the new nodes, and the
    arclength distance of the two samplings of one function is zero (index by index it is not)."""
    import casadi as ca

    from enginedyn.solvers.collocation import PeriodicCollocation
    from enginedyn.solvers.branch_tracer import Point, distance
    from enginedyn.solvers.orbit import resampled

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
    w_b = resampled(colloc.scheme, w_a, mesh_a, mesh_b)
    # the cubic is not periodic: compare away from the wrap (the last interval of b reaches past 4 pi)
    inside = colloc.nodes(mesh_b).ravel() < 4 * np.pi
    assert np.max(np.abs((w_b - w_b_exact).reshape(-1, 2)[inside])) < 1e-12
    a = Point(w=w_a, u=0.5, mesh=mesh_a, orbit=None, colloc=colloc)
    b = Point(w=w_b, u=0.5, mesh=mesh_b, orbit=None, colloc=colloc)
    assert distance(a, b) < 1e-12
    index_by_index = np.sqrt(np.mean((w_b - w_a) ** 2))
    assert index_by_index > 1e-2


# A narrow S-curve (two folds 0.07 % apart) at the end of a long branch: the flexible
# four-cylinder, low damping, 128 intervals; (value [Pa], mean_speed, twist_max, speed_min).
NARROW_S = [
    (550000.000000, 486.310544, 0.008564, 486.170870),
    (1563246.417073, 523.606199, 0.598949, 516.847594),
    (766691.953957, 646.299459, 0.010885, 646.139459),
    (784070.696695, 658.258750, 0.011497, 658.090342),
    (810231.701878, 676.031259, 0.013028, 675.848187),
    (828308.171435, 688.171625, 0.014889, 687.977672),
    (840685.118160, 696.347663, 0.020250, 696.114478),
    (842574.028704, 697.520678, 0.023370, 697.259544),
    (844248.276913, 698.444843, 0.028449, 698.134952),
    (845369.798263, 698.931451, 0.033519, 698.570193),
    (846780.735684, 699.348986, 0.041107, 698.909083),
    (847308.677688, 699.465220, 0.043925, 698.996877),
    (847434.512587, 699.493563, 0.044547, 699.019463),
    (847516.663373, 699.514434, 0.044916, 699.037398),
    (847573.850554, 699.533528, 0.045112, 699.052813),
    (847590.728721, 699.543154, 0.045118, 699.061004),
    (847594.678512, 699.548319, 0.045081, 699.065644),
    (847594.391354, 699.552655, 0.045023, 699.069712),
    (847588.306083, 699.558035, 0.044905, 699.075034),
    (847570.785786, 699.564325, 0.044683, 699.081746),
    (847533.874897, 699.571214, 0.044295, 699.089920),
    (847467.776589, 699.578296, 0.043654, 699.099583),
    (847362.587370, 699.585141, 0.042651, 699.110626),
    (847213.361289, 699.591357, 0.041168, 699.122398),
    (847033.607566, 699.596625, 0.039226, 699.132473),
    (846888.865297, 699.600699, 0.037906, 699.133543),
    (846976.572487, 699.603342, 0.038205, 699.107645),
    (847810.244994, 699.604097, 0.044010, 699.021924),
]


def test_a_narrow_s_curve_is_not_aclosed_loop():
    """The third strand of a narrow S passes within a tenth of a step of its first strand for one
    point: that point counts as a return, but a closed loop needs three in a row."""
    from enginedyn.solvers.special_points import RETURNS_TO_CLOSE, closed_loop, revisited

    points = [dict(zip(("value", "mean_speed", "twist_max", "speed_min"), row)) for row in NARROW_S]
    assert revisited(points) is not None
    assert all(closed_loop(points[:n]) is None for n in range(3, len(points) + 1))
    # a circle: closed RETURNS_TO_CLOSE - 1 points after its first return
    angles = np.linspace(0.0, 2.6 * np.pi, 60)
    circle = [{"value": np.cos(a), "mean_speed": np.sin(a), "twist_max": 0.0, "speed_min": np.sin(a)} for a in angles]
    first = next(n for n in range(3, 61) if revisited(circle[:n]) is not None)
    closed = next(n for n in range(3, 61) if closed_loop(circle[:n]) is not None)
    assert closed == first + RETURNS_TO_CLOSE - 1


@pytest.mark.parametrize("critical, before, after, kind", [
    (1.0, (1.0, -0.98, 0.3), (1.0, -1.02, 0.3), "fold_flip"),  # on a fold curve a multiplier passes -1
    (-1.0, (-1.0, 0.99, 0.3), (-1.0, 1.01, 0.3), "fold_flip"),  # on a period-doubling curve one passes +1
    (-1.0, (-1.0, -0.97, 0.3), (-1.0, -1.03, 0.3), "resonance_1_2"),  # a second -1
    (-1.0, (-1.0, -0.99 + 0.05j, -0.99 - 0.05j), (-1.0, -1.06, -0.95), "resonance_1_2"),  # a pair meets at -1
])
def test_codimension_two_test_functions_change_sign_only_at_their_point(critical, before, after, kind):
    """Each test function changes sign across its own point and keeps its sign across the other
    one's, with the critical multiplier (+1 or -1) on both sides."""
    from enginedyn.solvers.special_points import codimension_two_tests

    tests = codimension_two_tests(critical)
    for name, test in tests.items():
        f_before, f_after = test(np.array(before, dtype=complex)), test(np.array(after, dtype=complex))
        assert (f_before * f_after < 0) == (name == kind), name
    assert set(tests) == ({"fold_flip"} if critical > 0 else {"fold_flip", "resonance_1_2"})
