"""The profile-likelihood intervals of the per-cycle fit (enginedyn/solvers/transient_fit.py)
against closed forms: a quadratic profile gives the linearised interval, the profile of a
log-normal scale its exp(+-1.96 s) ends, and the intervals along a profile the linearised ones."""

import math

import numpy as np
import pytest

from enginedyn.solvers.identify import Z95
from enginedyn.solvers.transient_fit import curve_interval, profile_side


def test_quadratic_profile_ends_where_the_linearised_interval_does():
    calls = []

    def rise(v):
        calls.append(v)
        return ((v - 2.0) / 0.5) ** 2

    ends = [profile_side(rise, 2.0, sign * Z95 * 0.5, bound) for sign, bound in ((-1, -math.inf), (1, math.inf))]
    assert ends == pytest.approx([2.0 - Z95 * 0.5, 2.0 + Z95 * 0.5], abs=1e-12)
    assert len(calls) == 2  # one fit per side: the linearised end is the profile's


def test_profile_of_a_scale_is_asymmetric():
    """A scale J whose log is Gaussian (s = 0.3): the profile's ends are J exp(-+1.96 s), from a
    linearised half-width J s that misses both, found to the tolerance on the signed root."""
    s, j = 0.3, 0.1

    def rise(v):
        return (math.log(v / j) / s) ** 2 if v > 0 else math.inf

    lo = profile_side(rise, j, -Z95 * j * s, 0.0)
    hi = profile_side(rise, j, Z95 * j * s, math.inf)
    assert lo == pytest.approx(j * math.exp(-Z95 * s), rel=0.02 * s)
    assert hi == pytest.approx(j * math.exp(Z95 * s), rel=0.02 * s)


def test_open_and_bounded_sides():
    """A flat profile: None towards an infinite bound, the bound when it is finite; a failing fit: None."""
    flat = lambda v: 0.1 * abs(v)  # noqa: E731 - the level 3.84 only at |v| = 38
    assert profile_side(flat, 0.0, 1.0, math.inf) is None  # 1, 2, 4, 8: below the level
    assert profile_side(flat, 0.0, -1.0, -3.0) == -3.0
    assert profile_side(lambda v: math.inf if v > 0.5 else v * v, 0.0, 1.0, math.inf) is None


def test_intervals_along_a_linear_profile_are_the_linearised_ones():
    """Values linear in the profile's signed root (slope b) with a constant conditional std s:
    the hull is value -+ 1.96 sqrt(b^2 + s^2), the linearised interval with the profiled unknown free."""
    roots = np.array([-2.1, -1.0, 0.0, 0.7, 1.96])
    b, s = np.array([0.3, -2.0]), np.array([0.4, 0.5])
    values = 1.0 + roots[:, None] * b[None, :]
    lo, hi = curve_interval(roots, values, np.broadcast_to(s, values.shape))
    half = Z95 * np.hypot(b, s)
    assert lo == pytest.approx(1.0 - half, rel=1e-3)
    assert hi == pytest.approx(1.0 + half, rel=1e-3)
