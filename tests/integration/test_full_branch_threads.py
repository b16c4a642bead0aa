"""The whole low-damping 5.5 -> 20 bar branch (591 points, the knee of the resonance capture at
6.09 bar included) run with one and with two BLAS threads, in fresh processes at once: the same
points and special points. Some 380 s of CPU per run, so it is marked ``slow`` and left out of
the default run: ``pytest -m slow tests/integration/test_full_branch_threads.py``."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LOW_DAMPING = ROOT / "configs" / "four_cylinder_flexible_low_damping.yaml"
P_EFF = "operating_point.mean_effective_pressure"


def _sweep(threads: int, out: Path) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS=str(threads),
               MKL_NUM_THREADS=str(threads), ENGINEDYN_BLAS_THREADS=str(threads))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    argv = [sys.executable, "-m", "enginedyn", "sweep", str(LOW_DAMPING), "--param", P_EFF, "--start", "5.5 bar",
            "--stop", "20 bar", "--max-points", "1000", "--json", str(out), "--no-progress"]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


@pytest.mark.slow
def test_whole_branch_is_the_same_with_one_and_two_blas_threads(tmp_path):
    runs = {n: _sweep(n, tmp_path / f"threads_{n}.json") for n in (1, 2)}
    for n, proc in runs.items():
        _, err = proc.communicate(timeout=3600)
        assert proc.returncode == 0, (n, err)
    one, two = (json.loads((tmp_path / f"threads_{n}.json").read_text()) for n in (1, 2))
    assert one["points"][-1]["value"] == pytest.approx(20e5, rel=1e-12)  # it reaches the end
    assert [s["type"] for s in one["special_points"]] == [s["type"] for s in two["special_points"]]
    assert any(s["type"] == "fold" and abs(s["value"] - 6.0931e5) < 1e2 for s in one["special_points"])  # the knee
    assert len(one["points"]) == len(two["points"])
    for i, (p, q) in enumerate(zip(one["points"], two["points"])):
        assert q["value"] == pytest.approx(p["value"], rel=1e-8), i
        assert q["mean_speed"] == pytest.approx(p["mean_speed"], rel=1e-8), i
        assert q["stable"] == p["stable"], i
    for s, t in zip(one["special_points"], two["special_points"]):
        assert t["value"] == pytest.approx(s["value"], rel=1e-8)
