"""Error control of branches (docs/continuation.md, "Error control"): a fold located with error
tolerance 1e-8 against the same fold with 1e-10, and the estimate of a branch point against the
steady solver's estimate of the same orbit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import enginedyn
from tests.cli_helpers import one_line, run_main

SOFT = str(Path(__file__).resolve().parents[2] / "configs" / "single_cylinder_soft_coupling.yaml")
P_EFF = "operating_point.mean_effective_pressure"


@pytest.fixture(scope="module")
def model():
    return enginedyn.build_model(enginedyn.load_config(SOFT).with_overrides({"solver.intervals": 64}))


def _fold(model, tolerance):
    """The fold of the soft coupling's branch from 5.14 bar down (at 5.1358 bar), located with ``tolerance``."""
    branch = enginedyn.continuation(model, P_EFF, 5.14e5, 5.0e5, max_points=4, ds=0.1, error_tolerance=tolerance,
                                    progress=False)
    folds = [s for s in branch.special_points if s.type == "fold"]
    assert len(folds) == 1, branch.special_points
    return branch, folds[0]


def test_fold_stays_when_the_tolerance_is_tightened(model):
    branch, fold = _fold(model, 1e-8)
    assert fold.discretization_error <= 1e-8
    assert fold.intervals > 64  # 64 intervals err by 5e-6 here: refined
    # the first point's estimate holds on the mesh it was checked on; every point has its mesh size
    assert branch.points[0]["discretization_error"] <= 1e-8
    assert all("intervals" in p for p in branch.points)
    _, tight = _fold(model, 1e-10)
    assert tight.intervals > fold.intervals
    assert abs(fold.value - tight.value) < 1e-6 * tight.value
    assert abs(fold.mean_speed - tight.mean_speed) < 1e-6 * tight.mean_speed


def test_cli_sweep_error_tolerance(tmp_path):
    """A loose tolerance halves the 64 intervals; the first point's estimate is the steady solver's."""
    out = tmp_path / "b.json"
    argv = ["sweep", SOFT, "--set", "solver.intervals=64", "--param", P_EFF, "--start", "6 bar", "--stop", "5.9 bar",
            "--max-points", "3", "--error-tolerance", "1e-3", "--json", str(out), "--no-progress"]
    code, _, err = run_main(argv)
    assert code == 0, err
    points = json.loads(out.read_text())["points"]
    first = points[0]
    # 64 intervals err by 6e-6 and 32 by 4e-5 (docs/steady_state.md): 32 predicts 2.6e-3 on 16
    assert first["intervals"] == 32 and all(p["intervals"] == 32 for p in points)
    steady = enginedyn.steady_state(enginedyn.load_config(SOFT), intervals=32, estimate_error=True,
                                    parameters={P_EFF: 6e5})
    assert first["discretization_error"] == pytest.approx(steady.discretization_error, rel=0.05)
    # resumed: the run stays on the mesh size it had reached
    code, _, err = run_main([*argv[:argv.index("--max-points") + 1], "5", *argv[argv.index("--max-points") + 2:],
                             "--resume"])
    assert code == 0, err
    resumed = json.loads(out.read_text())["points"]
    assert len(resumed) == 5 and resumed[:3] == points and all(p["intervals"] == 32 for p in resumed)
    code, _, err = run_main([*argv[:-4], "-1"])
    assert code == 2
    one_line(err, "error tolerance")
