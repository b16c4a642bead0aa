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
    ((-0.98, 0.3), (-1.03, 0.3), "period_doubling", 0.03),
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
