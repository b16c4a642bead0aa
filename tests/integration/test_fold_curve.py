"""Fold curves (docs/continuation.md, "Fold curves") checked independently.

The fold of the soft-coupling branch in p_eff (5.136 bar on 32 intervals) continued in the
shaft stiffness k0: points at fixed k0 against folds located by one-parameter sweeps at that
k0; every point's Floquet multipliers against +1; the AD gradient of the fold test function
against central differences; the cusp in the shaft damping against one-parameter sweeps either
side of it; the fold system with the kinks as unknowns (one and four cylinders) against central
differences and, where a fold solved on one mesh runs away with its mesh, against the branch's
fold; the command line's files, --resume and its exit codes.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from enginedyn import InputError, build_model, continuation, continue_special_point, load_config, steady_state
from enginedyn.cli import main
from enginedyn.results import FoldCurve
from enginedyn.solvers import fold_curve
from tests.cli_helpers import one_line, run_cli, run_main

from .test_continuation import BAR, P_EFF, SOFT

K0 = "crankshaft.output_stiffness"
ZETA = "crankshaft.output_damping_ratio"
OVERRIDES = {"solver.intervals": 32}
K0_STOP = 560.0


@pytest.fixture(scope="module")
def model():
    return build_model(load_config(SOFT, OVERRIDES))


@pytest.fixture(scope="module")
def branch(model):
    branch = continuation(model, P_EFF, 6 * BAR, 4 * BAR, progress=False)
    assert [s.type for s in branch.special_points] == ["fold"]
    return branch


@pytest.fixture(scope="module")
def curve(model, branch):
    curve = continue_special_point(model, branch, 1, K0, 500.0, K0_STOP, progress=False)
    assert curve.end == "reached stop2", curve.end
    return curve


def _located_fold(model, k0: float) -> float:
    """The fold of an independent one-parameter sweep at fixed k0 [Pa]."""
    sweep = continuation(model, P_EFF, 6 * BAR, 4 * BAR, parameters={K0: k0}, progress=False)
    folds = [s.value for s in sweep.special_points if s.type == "fold"]
    assert len(folds) == 1
    return folds[0]


def test_fold_curve_agrees_with_one_parameter_folds(model, curve):
    first, last = curve.points[0], curve.points[-1]
    assert (first["value2"], last["value2"]) == (500.0, K0_STOP)
    # locate_fold stops when its parabolic estimate settles to 1e-6: 3.5e-6 relative from the
    # fold system here, which lies within 1e-8 of the extremum of densely sampled branch points
    for point in (first, last):
        assert point["value"] == pytest.approx(_located_fold(model, point["value2"]), rel=1e-5)
    assert last["value"] > first["value"] + 0.05 * BAR  # the curve moves: a stiffer shaft folds higher
    values2 = [p["value2"] for p in curve.points]
    assert np.all(np.diff(values2) > 0)  # no cusp on this stretch
    assert curve.special_points == []


def test_every_point_has_a_floquet_multiplier_at_one(curve):
    assert len(curve.points) >= 3
    for point in curve.points:
        m = np.array([complex(*z) for z in point["floquet_multipliers"]])
        nearest = m[np.argmin(np.abs(m - 1.0))]
        assert abs(nearest - 1.0) < 1e-6, (point["value2"], nearest)
        others = np.delete(m, np.argmin(np.abs(m - 1.0)))
        assert point["stable"] == bool(np.all(np.abs(others) < 1.0))
    assert all(p["stable"] for p in curve.points)  # the upper branch's fold: the other multipliers inside


def test_cusp_where_two_folds_meet_and_vanish(model, branch):
    # the fold rises with the damping until, near 0.115, it meets the S-curve's other fold
    curve = continue_special_point(model, branch, 1, ZETA, 0.01, 0.3, max_points=34, progress=False)
    assert [s.type for s in curve.special_points] == ["cusp"]
    cusp = curve.special_points[0]
    assert 0.1 < cusp.value2 < 0.13
    values2 = np.array([p["value2"] for p in curve.points])
    k = int(np.argmax(values2))
    assert cusp.value2 >= values2[k] and 3 < k < len(values2) - 3
    # the normal form's quadratic coefficient changes sign across the cusp
    quadratic = np.array([p["quadratic_coefficient"] for p in curve.points])
    assert np.all(quadratic[:k - 1] > 0) and np.all(quadratic[k + 2:] < 0)
    # independent one-parameter sweeps: two folds just below the cusp's damping, bracketing its
    # p_eff, and none just above
    below = continuation(model, P_EFF, 6 * BAR, 5 * BAR, parameters={ZETA: cusp.value2 - 0.005}, progress=False)
    folds = sorted(s.value for s in below.special_points if s.type == "fold")
    assert len(folds) == 2 and folds[0] < cusp.value < folds[1] and folds[1] - folds[0] < 0.02 * BAR
    above = continuation(model, P_EFF, 6 * BAR, 5 * BAR, parameters={ZETA: cusp.value2 + 0.005}, progress=False)
    assert above.special_points == [] and above.end == "reached stop"


def test_the_narrow_cusp_in_shaft_stiffness_is_passed(model):
    """At zeta0 = 0.07 the two folds close in a narrow cusp near k0 = 1610 N m/rad (0.12 mbar apart
    at 1600, the state 7 rad/s apart): the curve of the upper strand's fold runs up to it, turns,
    and comes back along the other fold; one-parameter sweeps have two folds just below the cusp's
    k0, and none above. (Solving G_w's fold on a mesh and moving the mesh onto its kinks put
    the cusp 0.16 N m/rad too low, where these sweeps still have two folds.)"""
    damped = {ZETA: 0.07}
    near = continuation(model, P_EFF, 8.95 * BAR, 8.92 * BAR, parameters={**damped, K0: 1600.0}, progress=False)
    assert [s.type for s in near.special_points] == ["fold", "fold"]
    first = min(range(2), key=lambda i: near.special_points[i].value)  # the upper strand's, at the lower p_eff
    curve = continue_special_point(model, near, first + 1, K0, 1590.0, 1630.0, parameters={**damped, K0: 1600.0},
                                   max_points=60, progress=False)
    assert [s.type for s in curve.special_points] == ["cusp"] and curve.end == "returned to start2"
    cusp = curve.special_points[0]
    values2 = np.array([p["value2"] for p in curve.points])
    assert 1605 < cusp.value2 < 1615 and 0 <= cusp.value2 - values2.max() < 0.05  # the turn: beyond every point
    quadratic = np.array([p["quadratic_coefficient"] for p in curve.points])
    assert quadratic[0] > 0 > quadratic[-1]  # the other fold: the normal form's coefficient of the other sign
    # 0.1 N m/rad below the cusp the sweep still has its two folds (0.01 Pa apart, 24 Pa below the
    # cusp: the curve climbs 2.4 mbar per N m/rad); 4 N m/rad above it none
    for offset, count in ((-0.1, 2), (4.0, 0)):
        sweep = continuation(model, P_EFF, cusp.value + 10.0, cusp.value - 60.0, ds_max=0.05,
                             parameters={**damped, K0: cusp.value2 + offset}, progress=False)
        folds = sorted(s.value for s in sweep.special_points if s.type == "fold")
        assert len(folds) == count, (offset, folds)
        if count:
            assert folds[1] - folds[0] < 1.0 and 10.0 < cusp.value - np.mean(folds) < 40.0


def test_fold_gradient_by_ad_matches_central_differences(model, branch):
    ft = fold_curve.FoldTracer(model, P_EFF, branch.start, branch.stop, K0, 500.0, K0_STOP)
    start = fold_curve._start(ft, branch, branch.special_points[0], 500.0)
    n = start.w.size
    rng = np.random.default_rng(1)
    w = start.w + 1e-3 * rng.standard_normal(n)  # off the fold: g and its gradient nonzero
    z = np.concatenate([w, start.u + [2e-3, 0.01]])
    frame = ft.frame(start.mesh, start.b, start.c, start.w, start.u, np.zeros(n), [0.0, 1.0])
    ev = ft.system.evaluate(z, frame)
    assert abs(ev.residual[n]) > 1e-9
    for direction in (rng.standard_normal(n + 2), np.eye(n + 2)[n], np.eye(n + 2)[n + 1]):
        h = 1e-3 / np.linalg.norm(direction)  # truncation ~1e-7 relative; shorter steps leave more rounding
        g = [ft.system.evaluate(z + s * h * direction, frame, False).residual[n] for s in (1, -1)]
        fd = (g[0] - g[1]) / (2 * h)
        assert ev.g_z @ direction == pytest.approx(fd, rel=1e-5, abs=1e-10 * np.abs(ev.g_z) @ np.abs(direction))


def test_kink_fold_system_derivatives_match_central_differences(model, branch):
    """With the kinks as unknowns (z = [w; kappa; u]): the AD gradient of the fold test function
    and the whole Newton Jacobian (J^-1 applied to central differences of the residual gives the
    direction back) at a point off the fold."""
    ft = fold_curve.FoldTracer(model, P_EFF, branch.start, branch.stop, K0, 500.0, K0_STOP)
    start = fold_curve._start(ft, branch, branch.special_points[0], 500.0)
    placed, _ = ft.placed(start.w, start.u, start.mesh, ())
    n, d = start.w.size, placed.index.size
    rng = np.random.default_rng(2)
    z = ft.kinks.start(start.w, start.u, placed) + np.concatenate([1e-3 * rng.standard_normal(n), 1e-3 * rng.standard_normal(d),
                                                                   [2e-3, 0.01]])
    frame = ft.frame(placed.mesh, start.b, start.c, start.w, start.u, np.zeros(n), [0.0, 1.0])
    ev = ft.kinks.evaluate(z, frame, placed)
    assert abs(ev.residual[n + d]) > 1e-9
    layout = ft.kinks.layout(placed.index)
    for part in (slice(0, n), slice(n, n + d), slice(n + d, None)):  # w, the kinks, the parameters
        direction = np.zeros(z.size)
        direction[part] = rng.standard_normal(direction[part].size)
        h = 1e-4 / np.linalg.norm(direction)
        r = [ft.kinks.evaluate(z + s * h * direction, frame, placed, False).residual for s in (1, -1)]
        fd = (r[0] - r[1]) / (2 * h)
        g = ev.g_z @ direction
        assert g == pytest.approx(fd[n + d], rel=1e-5, abs=1e-10 * np.abs(ev.g_z) @ np.abs(direction))
        back = layout.newton(ev.jacobian, fd).full().ravel()
        assert np.max(np.abs(back - direction)) < 1e-5 * np.max(np.abs(direction))


def test_kink_fold_system_of_four_cylinders_matches_central_differences():
    """Four cylinders, 16 kinks, cylinder pairs sharing their nominal dead centres (each moved
    copy its own boundary) and the start kink closing the mesh: the kinks sit on their
    boundaries at a steady state, and the Jacobian and g_z agree with central differences."""
    model = build_model(load_config(SOFT.parent / "four_cylinder_flexible.yaml", OVERRIDES))
    orbit = steady_state(model)
    p0 = float(model.p0[model.parameter_index(P_EFF)])
    key2 = "crankshaft.throw_stiffness"
    k2 = float(model.p0[model.parameter_index(key2)])
    ft = fold_curve.FoldTracer(model, P_EFF, p0, 0.9 * p0, key2, k2, 1.1 * k2)
    point = ft.tracer.point_from_orbit(orbit, 0.0)
    u = np.zeros(2)
    placed, (w,) = ft.placed(point.w, u, point.mesh, (point.w,))
    n, d = w.size, placed.index.size
    assert d == 16 and np.unique(placed.index).size == 16
    rng = np.random.default_rng(3)
    b, c = (x / np.linalg.norm(x) for x in rng.standard_normal((2, ft.steady.colloc.ny)))
    frame = ft.frame(placed.mesh, b, c, w, u, np.zeros(n), [0.0, 1.0])
    on = ft.kinks.evaluate(ft.kinks.start(w, u, placed), frame, placed, False)
    assert np.max(np.abs(on.residual[n:n + d])) < 1e-10  # every kink on its boundary
    z = ft.kinks.start(w, u, placed) + np.concatenate([1e-4 * rng.standard_normal(n + d), [1e-3, 1e-3]])
    ev = ft.kinks.evaluate(z, frame, placed)
    layout = ft.kinks.layout(placed.index)
    for part in (slice(0, n), slice(n, n + d), slice(n + d, None)):
        direction = np.zeros(z.size)
        direction[part] = rng.standard_normal(direction[part].size)
        h = 1e-5 / np.linalg.norm(direction)
        r = [ft.kinks.evaluate(z + s * h * direction, frame, placed, False).residual for s in (1, -1)]
        fd = (r[0] - r[1]) / (2 * h)
        assert ev.g_z @ direction == pytest.approx(fd[n + d], rel=1e-4)
        back = layout.newton(ev.jacobian, fd).full().ravel()
        assert np.max(np.abs(back - direction)) < 1e-4 * np.max(np.abs(direction))


def test_a_fold_whose_mesh_follows_its_kinks_is_the_branch_fold(model):
    """On the lower strand's fold at zeta0 = 0.07 and k0 = 900 N m/rad the fold of G_w solved on
    one mesh runs away when its mesh is moved onto its kinks (each move up to 1.9 times the one
    before): with the kinks as unknowns the curve starts on the branch's fold, which the branch
    located as the turn of its kink-following points, and 60 N m/rad on meets a sweep's fold."""
    damped = {ZETA: 0.07, K0: 900.0}
    branch = continuation(model, P_EFF, 7.3 * BAR, 6.9 * BAR, parameters=damped, progress=False)
    folds = [k for k, s in enumerate(branch.special_points) if s.type == "fold"]
    lower = max(folds, key=lambda k: branch.special_points[k].value)  # the lower strand's: the higher p_eff
    fold = branch.special_points[lower]
    curve = continue_special_point(model, branch, lower + 1, K0, 900.0, 960.0, parameters=damped, progress=False)
    assert curve.end == "reached stop2"
    assert curve.points[0]["value"] == pytest.approx(fold.value, rel=1e-7)
    assert curve.points[0]["mean_speed"] == pytest.approx(fold.mean_speed, rel=1e-5)
    sweep = continuation(model, P_EFF, 7.35 * BAR, 7.15 * BAR, parameters={**damped, K0: 960.0}, progress=False)
    there = max(s.value for s in sweep.special_points if s.type == "fold")
    assert curve.points[-1]["value"] == pytest.approx(there, rel=1e-6)


def test_a_step_to_non_finite_values_fails_the_correction(model, branch):
    # a predictor can leave the region where the model is defined (a speed through zero): the
    # Jacobian's entries are then not finite, and the corrector reports a failure (the step is
    # halved) instead of handing NaNs to the LU
    ft = fold_curve.FoldTracer(model, P_EFF, branch.start, branch.stop, K0, 500.0, K0_STOP)
    start = fold_curve._start(ft, branch, branch.special_points[0], 500.0)
    frame = ft.frame(start.mesh, start.b, start.c, start.w, start.u, np.zeros(start.w.size), [0.0, 1.0])
    z = np.concatenate([start.w, start.u])
    assert ft.system.correct(z, frame, 1e-8) is not None  # the fold itself
    z[:start.w.size] = np.nan
    assert ft.system.correct(z, frame, 1e-8) is None


def test_bad_arguments_are_input_errors(model, branch):
    with pytest.raises(InputError, match="point 2: the branch has 1 special point"):
        continue_special_point(model, branch, 2, K0, 500.0, 600.0)
    with pytest.raises(InputError, match="outside"):
        continue_special_point(model, branch, 1, K0, 550.0, 600.0)
    with pytest.raises(InputError, match="the branch's own parameter"):
        continue_special_point(model, branch, 1, P_EFF, 5 * BAR, 6 * BAR)


def test_cli_files_resume_and_exit_codes(branch, curve, tmp_path, capsys):
    saved = tmp_path / "branch.json"
    branch.save(saved)
    out = tmp_path / "curve.json"
    common = ["sweep2", str(SOFT), "--set", "solver.intervals=32", "--from-branch", str(saved), "--point", "1",
              "--param2", K0, "--start2", "500 N*m/rad", "--stop2", f"{K0_STOP}", "--no-progress"]
    run = run_cli([*common, "--max-points", "3", "--json", str(out), "--csv", str(tmp_path / "c.csv"),
                   "--plot", str(tmp_path / "c.png")])
    assert run.returncode == 0, run.stderr
    first = FoldCurve.load(out)
    assert len(first.points) == 3 and first.parameter2 == K0
    with open(tmp_path / "c.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["value2"]) for r in rows] == pytest.approx([p["value2"] for p in first.points], rel=1e-9)
    assert (tmp_path / "c.png").stat().st_size > 0
    run = run_cli([*common, "--max-points", "5", "--json", str(out), "--resume"])
    assert run.returncode == 0, run.stderr
    resumed = json.loads(out.read_text())
    assert len(resumed["points"]) == 5
    # the same curve as in one run: the points agree with the module's uninterrupted one
    for got, want in zip(resumed["points"], curve.points[:5]):
        assert got["value"] == pytest.approx(want["value"], rel=1e-9)
        assert got["value2"] == pytest.approx(want["value2"], rel=1e-9)

    # bad input, in this process (the console script's main)
    data = json.loads(saved.read_text())
    data["special_points"][0]["type"] = "stall"
    (tmp_path / "stall.json").write_text(json.dumps(data))
    for argv, text in (([*common[:7], "5", *common[8:]], "--point 5"),
                       ([*common[:9], "no.such.key", *common[10:]], "--param2 no.such.key"),
                       ([*common[:5], str(tmp_path / "missing.json"), *common[6:]], "--from-branch: no such file"),
                       ([*common[:5], str(tmp_path / "stall.json"), *common[6:]], "not a fold"),
                       ([*common, "--ds-max", "0"], "--ds-max: need a step in (0, 1]")):
        assert main(argv) == 2
        one_line(capsys.readouterr().err, text)
    # a fold at the branch's first point, at a speed no steady state there has
    first_point = data["points"][0] | {"mean_speed": 0.5 * data["points"][0]["mean_speed"]}
    data |= {"points": [first_point], "special_points": [
        {"type": "fold", "value": first_point["value"], "mean_speed": first_point["mean_speed"]}]}
    (tmp_path / "off.json").write_text(json.dumps(data))
    assert main([*common[:5], str(tmp_path / "off.json"), *common[6:], "--json", str(tmp_path / "f.json")]) == 3
    one_line(capsys.readouterr().err, "could not be re-solved")
    assert json.loads((tmp_path / "f.json").read_text())["points"] == []


def test_cli_curve_whose_corrector_fails_exits_3_and_writes_the_curve(branch, tmp_path, monkeypatch):
    """A curve whose corrector fails before stop2 is a solver failure: exit 3, the reason on
    stderr, the points found so far written."""
    saved, out = tmp_path / "branch.json", tmp_path / "curve.json"
    branch.save(saved)
    real, calls = fold_curve.FoldTracer.step, []

    def failing_after_two(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs) if len(calls) <= 2 else None

    monkeypatch.setattr(fold_curve.FoldTracer, "step", failing_after_two)
    code, stdout, stderr = run_main(["sweep2", str(SOFT), "--set", "solver.intervals=32", "--from-branch", str(saved),
                                     "--point", "1", "--param2", K0, "--start2", "500", "--stop2", "560",
                                     "--json", str(out), "--no-progress"])
    assert code == 3
    one_line(stderr, f"corrector failed at {K0}")
    data = json.loads(out.read_text())
    assert len(data["points"]) == 3 and data["end"].startswith("corrector failed")
