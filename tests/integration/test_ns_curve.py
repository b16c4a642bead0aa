"""Neimark–Sacker curves (docs/continuation.md, "Neimark–Sacker curves") checked independently.

The low-damping soft coupling on 32 intervals, swept up from 4 bar: the pair of multipliers of
its period-1 orbits leaves the unit circle at 7.486 bar (638 rad/s, argument 0.058 rad). That
point continued in the shaft damping: every point's pair on the unit circle at the angle the
point reports, the curve's start on the branch's Neimark–Sacker point and its end on the one an
independent sweep at the other damping locates; its files.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from enginedyn import build_model, continuation, continue_special_point, load_config
from enginedyn.solvers import fold_curve

from .test_continuation import BAR, P_EFF, SOFT_PD

OVERRIDES = {"solver.intervals": 32}
ZETA = "crankshaft.output_damping_ratio"
ZETA_STOP = 0.00505


def _neimark_sacker(model, stop: float, parameters=None):
    """The sweep from 4 bar up to ``stop``, just past its one special point: a Neimark–Sacker point
    (before the fold that follows it)."""
    branch = continuation(model, P_EFF, 4 * BAR, stop, parameters=parameters, progress=False)
    assert [s.type for s in branch.special_points] == ["neimark_sacker"]
    return branch


@pytest.fixture(scope="module")
def model():
    return build_model(load_config(SOFT_PD, OVERRIDES))


@pytest.fixture(scope="module")
def branch(model):
    return _neimark_sacker(model, 7.52 * BAR)


@pytest.fixture(scope="module")
def curve(model, branch):
    return continue_special_point(model, branch, 1, ZETA, 0.005, ZETA_STOP, progress=False)


def test_neimark_sacker_curve_in_the_shaft_damping(model, branch, curve):
    assert curve.kind == "neimark_sacker" and curve.end == "reached stop2", curve.end
    assert curve.special_points == []
    for p in curve.points:
        mu = np.array([complex(*m) for m in p["floquet_multipliers"]])
        pair = mu[np.argmin(np.abs(mu - np.exp(1j * p["angle"])))]
        assert abs(abs(pair) - 1.0) < 1e-8 and abs(abs(np.angle(pair)) - p["angle"]) < 1e-8
        assert 0.04 < p["angle"] < 0.08 and p["stable"]  # the third multiplier inside the circle
    first, last = curve.points[0], curve.points[-1]
    assert (first["value2"], last["value2"]) == (0.005, ZETA_STOP)
    assert first["value"] == pytest.approx(branch.special_points[0].value, rel=1e-6)
    other = _neimark_sacker(model, 7.53 * BAR, {ZETA: ZETA_STOP})
    assert last["value"] == pytest.approx(other.special_points[0].value, rel=1e-6)
    assert last["value"] - first["value"] > 0.01 * BAR  # far more than the tolerance: more damping, later


def test_neimark_sacker_curve_files(curve, tmp_path):
    curve.save(tmp_path / "ns.json", tmp_path / "ns.csv")
    assert json.loads((tmp_path / "ns.json").read_text())["kind"] == "neimark_sacker"
    header = (tmp_path / "ns.csv").read_text().splitlines()[0].split(",")
    assert {"angle", "value2"} <= set(header)


def test_test_function_gradient_by_ad_matches_central_differences(model, branch):
    """The AD gradient of g = Re g + i Im g (four real contractions, and theta through the closing
    rows) against central differences of the bordered solve, off the curve."""
    ft = fold_curve.FoldTracer(model, P_EFF, branch.start, branch.stop, ZETA, 0.005, ZETA_STOP, kind="neimark_sacker")
    start = fold_curve._start(ft, branch, branch.special_points[0], 0.005)
    n = start.w.size
    rng = np.random.default_rng(2)
    z = np.concatenate([start.w + 1e-3 * rng.standard_normal(n), start.u + [2e-3, 0.01, 0.003]])
    frame = ft.frame(start.mesh, start.b, start.c, start.w, start.u, np.zeros(n), np.eye(3)[1])
    ev = ft.system.evaluate(z, frame)
    assert np.all(np.abs(ev.residual[n:n + 2]) > 1e-9)
    for direction in (rng.standard_normal(n + 3), *np.eye(n + 3)[n:]):
        h = 1e-4 / np.linalg.norm(direction)  # g bends fast in theta near the pair: truncation ~1e-6 relative
        g = [ft.system.evaluate(z + s * h * direction, frame, False).residual[n:n + 2] for s in (1, -1)]
        fd = (g[0] - g[1]) / (2 * h)
        ad = ev.g_z @ direction
        scale = 1e-10 * np.abs(ev.g_z) @ np.abs(direction)
        assert ad.real == pytest.approx(fd[0], rel=1e-5, abs=scale)
        assert ad.imag == pytest.approx(fd[1], rel=1e-5, abs=scale)


@pytest.mark.parametrize("angles, multipliers, expect", [
    ((0.02, -0.01), (0.95, 0.95), "resonance_1_1"),  # the pair's angle through 0
    ((3.12, 3.16), (0.95, 0.95), "resonance_1_2"),  # through pi
    ((0.5, 0.5), (0.98, 1.02), "fold_neimark_sacker"),  # a real multiplier through +1
])
def test_codimension_two_points_of_a_neimark_sacker_curve(angles, multipliers, expect):
    """Located at the root of the linear interpolation of the test function between two points:
    sin(theta) for the resonances, -det(I - M) for fold_neimark_sacker, whose factor from the pair
    on the unit circle is positive."""
    ft = SimpleNamespace(kind="neimark_sacker", flip=False, key2=ZETA, values=lambda u: (u[0], u[1]))

    def point(k):
        theta = angles[k]
        pair = np.exp(1j * theta)
        m = [pair, np.conj(pair), multipliers[k]]
        return SimpleNamespace(u=np.array([10.0 + k, 20.0 + k, theta]), orbit=SimpleNamespace(
            floquet_multipliers=m, mean_speed=600.0 + k))

    (found,) = fold_curve.codimension_two(ft, point(0), point(1))
    if expect == "fold_neimark_sacker":
        x = 0.02 / 0.04  # 1 - mu goes 0.02 -> -0.02
    else:
        s = np.sin(angles)
        x = s[0] / (s[0] - s[1])
    assert found.type == expect
    assert (found.value, found.value2, found.mean_speed) == pytest.approx((10.0 + x, 20.0 + x, 600.0 + x), rel=1e-12)
