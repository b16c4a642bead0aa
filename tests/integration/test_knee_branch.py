"""The branch of the low-damping flexible four-cylinder past its resonance capture: a
Neimark–Sacker point (a file of its own, the longest branch of the suite, so that it runs beside
the other continuation tests)."""

from __future__ import annotations

import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from tests.integration.test_continuation import BAR, P_EFF, ROOT, _nearest, _recorded

LOW_DAMPING = ROOT / "configs" / "four_cylinder_flexible_low_damping.yaml"


def test_neimark_sacker_located_on_the_flexible_engine():
    """Four cylinders, k0 = 0.1 MN m/rad, zeta = 0.001 (Fig. 9d inset), swept 5.5 -> 20 bar: past the
    resonance capture at 524 rad/s the branch climbs to ~840 rad/s, where a complex pair of
    multipliers (argument 1.3 deg) leaves the unit circle at 11.1058 bar (the same value to 2e-6 on
    256 intervals). Independent steady solves 1e-5 either side of the located value have that pair
    inside and outside the circle."""
    model = build_model(load_config(LOW_DAMPING))
    branch, orbits = _recorded(model, P_EFF, 5.5 * BAR, 20 * BAR, max_points=200)
    ns = [s for s in branch.special_points if s.type == "neimark_sacker" and 800 < s.mean_speed < 900]
    assert ns, branch.special_points
    value = ns[0].value
    assert value == pytest.approx(11.1058 * BAR, rel=1e-4)
    k = _nearest(branch, value, ns[0].mean_speed)
    moduli = []
    for rel in (-1e-5, 1e-5):
        orbit = steady_state(model, parameters={P_EFF: value * (1 + rel)}, guess=orbits[k])
        assert orbit.mean_speed == pytest.approx(ns[0].mean_speed, rel=1e-6)  # the same branch
        mu = np.asarray(orbit.floquet_multipliers)
        pair = mu[np.abs(mu.imag) > 1e-6]
        moduli.append(float(np.abs(pair[np.argmin(np.abs(np.abs(pair) - 1.0))])))
    assert moduli[0] < 1.0 < moduli[1], moduli
