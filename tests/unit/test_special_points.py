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
