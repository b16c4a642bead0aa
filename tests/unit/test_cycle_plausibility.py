"""The per-cycle fit's warning for levels that no engine has (mean level above MAX_MEAN_LEVEL)."""

import numpy as np

from enginedyn.solvers.transient_fit import negative_work_warning


def test_levels_averaging_far_above_one_warn_and_others_do_not():
    healthy = np.zeros((20, 4))
    cut = np.ones((20, 4)) + 0.15 * np.random.default_rng(1).standard_normal((20, 4))  # an ignition cut, with noise
    assert negative_work_warning(healthy, 14.6) is None
    assert negative_work_warning(cut, 14.6) is None
    assert negative_work_warning(np.full((5, 4), 1.19), 2.0) is None  # real misfires do a little negative work
    assert negative_work_warning(np.empty((0, 4)), 14.6) is None
    message = negative_work_warning(np.full((20, 1), 1.65), -14.6)  # the cylinder absorbing 65 % of its work
    assert message is not None and "1.65 > 1.2" in message and "-14.6 N m" in message
