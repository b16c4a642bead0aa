"""Shared fixtures: the bundled configs; one BLAS thread per test process.

This file is loaded before the worker processes start, so they inherit the thread limits: the
small dense solves gain nothing from a second thread, and two workers on two cores would
otherwise oversubscribe them.
"""

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import pytest  # noqa: E402

from tests.configs import raw_config  # noqa: E402


@pytest.fixture
def rigid_raw():
    return raw_config("four_cylinder_rigid.yaml")


@pytest.fixture
def flexible_raw():
    return raw_config("four_cylinder_flexible.yaml")
