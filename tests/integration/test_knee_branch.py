"""The branch of the low-damping flexible four-cylinder through the knee of its resonance capture
and on to a Neimark–Sacker point (a file of its own, the longest branch of the suite, so that it
runs beside the other continuation tests)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from tests.integration.test_continuation import BAR, P_EFF, ROOT, _march, _nearest, _recorded

LOW_DAMPING = ROOT / "configs" / "four_cylinder_flexible_low_damping.yaml"
KNEE_P_EFF, KNEE_SPEED = 6.0931 * BAR, 529.9  # fold at the knee of the resonance capture at 524 rad/s
NS_P_EFF, NS_SPEED = 8.54820 * BAR, 699.596  # first Neimark-Sacker point past the knee (its root by steady solves)


@pytest.fixture(scope="module")
def low_damping_branch():
    """Four cylinders, k0 = 0.1 MN m/rad, zeta = 0.001 (Fig. 9d inset), from 5.5 bar towards 20 bar,
    up to past the first Neimark-Sacker point after the knee (~point 250)."""
    model = build_model(load_config(LOW_DAMPING))
    branch, orbits = _recorded(model, P_EFF, 5.5 * BAR, 20 * BAR, max_points=270)
    return model, branch, orbits


def test_low_damping_branch_turns_at_the_knee(low_damping_branch):
    """Up the resonance capture at 524 rad/s to its fold at 15.79 bar, back down its unstable strand
    to the fold at 6.0931 bar: the knee, where the start of the capture (below 523 rad/s) lies within
    a default step of the fold's tip. The branch turns there and climbs away from 524 rad/s, through
    the capture at 600 rad/s (folds at 7.1478 and 7.0367 bar) into the one at 700 rad/s (folds at
    8.4759 and 8.4688 bar at its start). Past the knee its points up to 6.5 bar are the natural
    continuation (warm-started steady solves in 0.05 bar steps) from just past the fold."""
    model, branch, orbits = low_damping_branch
    folds = [s.value for s in branch.special_points if s.type == "fold"]
    expected = [15.79, 6.0931, 7.1478, 7.0367, 8.4759, 8.4688]
    assert folds[:len(expected)] == pytest.approx([v * BAR for v in expected], rel=5e-4), folds
    points = branch.points
    k = _nearest(branch, KNEE_P_EFF, KNEE_SPEED)
    assert not any(p["stable"] for p in points[k - 5:k - 1]) and all(p["stable"] for p in points[k + 1:k + 6])
    after = [i for i in range(k, len(points)) if points[i]["value"] < 7 * BAR]
    assert min(points[i]["mean_speed"] for i in after) > 528  # never back on the capture's start
    seed = k + 1
    values = sorted({points[i]["value"] for i in after if points[seed]["value"] < points[i]["value"] <= 6.5 * BAR})
    assert len(values) >= 3
    marched = _march(model, orbits[seed], values)
    for i in after:
        if points[i]["value"] in marched:
            assert points[i]["mean_speed"] == pytest.approx(marched[points[i]["value"]].mean_speed, rel=1e-7), i


def test_neimark_sacker_located_on_the_flexible_engine(low_damping_branch):
    """Past the knee, the first Neimark-Sacker point: on the capture at 700 rad/s a complex pair of
    multipliers (argument 1.34 deg) leaves the unit circle at 8.5482 bar (the root by steady solves:
    8.548202 bar on 64 intervals, 8.548201 on 256). The pair's modulus changes by only 4e-6 per 1e-4
    of p_eff there, and the located value lies within 2e-5 of the root: independent steady solves
    5e-5 either side of it have the pair inside and outside the circle."""
    model, branch, orbits = low_damping_branch
    ns = [s for s in branch.special_points if s.type == "neimark_sacker" and s.value < 12 * BAR]
    assert ns, branch.special_points
    value = ns[0].value
    assert value == pytest.approx(NS_P_EFF, rel=3e-5)
    assert ns[0].mean_speed == pytest.approx(NS_SPEED, rel=1e-5)
    # the seed on the located point's strand: the branch comes back past 8.55 bar 1.3 rad/s faster
    k = _nearest(branch, value, ns[0].mean_speed, window=0.5)
    moduli = []
    for rel in (-5e-5, 5e-5):
        orbit = steady_state(model, parameters={P_EFF: value * (1 + rel)}, guess=orbits[k])
        assert orbit.mean_speed == pytest.approx(ns[0].mean_speed, rel=1e-6)  # the same branch
        mu = np.asarray(orbit.floquet_multipliers)
        pair = mu[np.abs(mu.imag) > 1e-6]
        moduli.append(float(np.abs(pair[np.argmin(np.abs(np.abs(pair) - 1.0))])))
    assert moduli[0] < 1.0 < moduli[1], moduli


def _sweep_process(threads: int, out: Path) -> subprocess.Popen:
    """``enginedyn sweep`` of the low-damping engine from 6.25 to 6 bar in a fresh process whose BLAS
    uses ``threads`` threads (the variables only act when the process starts)."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS=str(threads),
               MKL_NUM_THREADS=str(threads), ENGINEDYN_BLAS_THREADS=str(threads))  # the library's own limit too
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    argv = [sys.executable, "-m", "enginedyn", "sweep", str(LOW_DAMPING), "--param", P_EFF, "--start", "6.25 bar",
            "--stop", "6 bar", "--json", str(out), "--no-progress"]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def test_knee_branch_is_the_same_with_one_and_two_blas_threads(tmp_path):
    """The branch through the knee (from 6.25 bar down the stable strand above it, round the fold at
    6.0931 bar, back up the unstable strand past 6.25 bar), run with one and with two BLAS threads:
    the same points. (Over this short range the parameter weighs 58 times more in the arclength
    metric than over 5.5-20 bar, and the capture's start is far from the fold: this checks that the
    run does not depend on the thread count, the branch from 5.5 bar above checks the knee. The whole
    5.5-20 bar branch, 591 points, takes some 380 s of CPU per run: ``scripts/reliability.py --branch``
    compares it.) Every point passes its self-check."""
    runs = {n: _sweep_process(n, tmp_path / f"threads_{n}.json") for n in (1, 2)}
    for n, proc in runs.items():
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, (n, err)
    one, two = (json.loads((tmp_path / f"threads_{n}.json").read_text()) for n in (1, 2))
    assert one["end"] == two["end"] == "returned past start"
    assert [s["type"] for s in one["special_points"]] == ["fold"]
    assert one["special_points"][0]["value"] == pytest.approx(KNEE_P_EFF, rel=1e-4)
    assert len(one["points"]) == len(two["points"]) >= 10
    for i, (p, q) in enumerate(zip(one["points"], two["points"])):
        assert q["value"] == pytest.approx(p["value"], rel=1e-8), i
        assert q["mean_speed"] == pytest.approx(p["mean_speed"], rel=1e-8), i
        assert q["stable"] == p["stable"], i
        assert p["converged"] and q["converged"], (i, p["self_check"]["reason"], q["self_check"]["reason"])
    assert one["special_points"][0]["value"] == pytest.approx(two["special_points"][0]["value"], rel=1e-8)
