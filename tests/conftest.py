"""Shared fixtures: the bundled configs."""

import pytest

from tests.configs import raw_config


@pytest.fixture
def rigid_raw():
    return raw_config("four_cylinder_rigid.yaml")


@pytest.fixture
def flexible_raw():
    return raw_config("four_cylinder_flexible.yaml")
