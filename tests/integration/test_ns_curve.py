"""Neimark–Sacker curves (docs/continuation.md, "Neimark–Sacker curves") checked independently.

The low-damping soft coupling on 32 intervals, swept up from 4 bar: the pair of multipliers of
its period-1 orbits leaves the unit circle at 7.486 bar (638 rad/s, argument 0.058 rad). That
point continued in the shaft damping: every point's pair on the unit circle at the angle the
point reports, the curve's start on the branch's Neimark–Sacker point and its end on the one an
independent sweep at the other damping locates; its files.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from enginedyn import build_model, continuation, continue_special_point, load_config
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
