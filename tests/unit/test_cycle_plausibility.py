"""The per-cycle fit's warning for levels that no firing engine has (mean level above 1)."""

import numpy as np

from enginedyn.solvers.transient_fit import negative_work_warning


def test_levels_averaging_above_one_warn_and_others_do_not():
    healthy = np.zeros((20, 4))
    cut = np.ones((20, 4))  # an ignition cut: no indicated work, not negative
    cut[0, 0] = 0.9
    assert negative_work_warning(healthy, 14.6) is None
    assert negative_work_warning(cut, 14.6) is None
    assert negative_work_warning(np.empty((0, 4)), 14.6) is None
    message = negative_work_warning(np.full((20, 1), 1.65), -14.6)  # the cylinder absorbing 65 % of its work
    assert message is not None and "1.65 > 1" in message and "-14.6 N m" in message
