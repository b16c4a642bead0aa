"""Branches of steady states by continuation (docs/continuation.md) checked independently.

Every branch number is recomputed another way: branch points by independent steady solves at
the same parameter, the located fold by the extremum of a densely sampled branch, the
stability flags by time marching from the orbits (the Sommerfeld jump of the soft coupling),
checkpoint/resume against an uninterrupted run, and the command line's files.

The soft-coupling config (one cylinder, soft shaft to a heavy load) has a branch in p_eff that
folds near p_eff = 5.1358 bar: a stable upper branch (~856 rad/s at 6 bar) and an unstable lower
one (~668 rad/s at 6 bar) coexist above the fold.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from enginedyn import InputError, build_model, continuation, load_config, simulate, steady_state
from enginedyn.errors import ConvergenceWarning
from enginedyn.physics.cycle import CYCLE
from enginedyn.results import Branch
from enginedyn.solvers import branch_tracer, periodic, selfcheck
from enginedyn.solvers import continuation as continuation_module
from tests.cli_helpers import one_line, run_cli, run_main

ROOT = Path(__file__).resolve().parents[2]
RIGID = ROOT / "configs" / "four_cylinder_rigid.yaml"
SOFT = ROOT / "configs" / "single_cylinder_soft_coupling.yaml"
P_EFF = "operating_point.mean_effective_pressure"
BAR = 1e5
FOLD_P_EFF = 5.1358e5  # known fold of the soft-coupling branch [Pa]


def _recorded(model, *args, run=continuation, **kwargs) -> tuple[Branch, list]:
    """A continuation run (or another ``run`` that builds a branch), with the orbit of every
    branch point (``Branch.add_point`` wrapped)."""
    orbits = []
    add_point = Branch.add_point

    def recording(self, orbit, value, extra=None):
        orbits.append(orbit)
        add_point(self, orbit, value, extra)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Branch, "add_point", recording)
        branch = run(model, *args, progress=False, **kwargs)
    assert len(orbits) == len(branch.points)
    return branch, orbits


@pytest.fixture(scope="module")
def rigid_model():
    return build_model(load_config(RIGID))


@pytest.fixture(scope="module")
def soft_model():
    return build_model(load_config(SOFT))


@pytest.fixture(scope="module")
def rigid_branch(rigid_model):
    """Rigid four-cylinder from 2 to 4 bar (reaches 4 bar in ~21 points)."""
    return continuation(rigid_model, P_EFF, 2 * BAR, 4 * BAR, max_points=25, progress=False)


@pytest.fixture(scope="module")
def soft_branch(soft_model):
    """Soft coupling from 6 bar down: upper branch, fold, lower branch back past 6 bar."""
    branch, orbits = _recorded(soft_model, P_EFF, 6 * BAR, 4 * BAR)
    assert branch.end == "returned past start", branch.end
    return branch, orbits


def _fold_index(branch: Branch) -> int:
    return int(np.argmin([p["value"] for p in branch.points]))


def _march(model, orbit, targets, max_step: float = 0.05 * BAR) -> dict[float, object]:
    """Natural-parameter continuation in p_eff by warm-started steady solves (independent of the
    branch NLP): from ``orbit`` through the increasing ``targets``, in steps of at most ``max_step``."""
    value, found = orbit.parameters[P_EFF], {}
    for target in targets:
        n = max(1, math.ceil((target - value) / max_step))
        for v in np.linspace(value, target, n + 1)[1:]:
            orbit = steady_state(model, parameters={P_EFF: float(v)}, guess=orbit)
        value = target
        found[target] = orbit
    return found


@pytest.fixture(scope="module")
def soft_lower(soft_model, soft_branch):
    """The lower branch by natural continuation, from a branch orbit just past the fold up to 6 bar
    and through the p_eff of every lower-branch point up to 6.1 bar."""
    branch, orbits = soft_branch
    k = _fold_index(branch)
    seed = k + 2
    assert not orbits[seed].stable
    start = branch.points[seed]["value"]
    values = {p["value"] for p in branch.points[seed + 1:] if start < p["value"] <= 6.1 * BAR}
    return _march(soft_model, orbits[seed], sorted(values | {6 * BAR}))


# ---------------------------------------------------------------------------------------------
# 1. branch points = independent steady solves at the same parameter


def test_rigid_branch_points_match_cold_steady_solves(rigid_model, rigid_branch):
    points = rigid_branch.points
    assert rigid_branch.end == "reached stop"
    assert len(points) >= 10
    picks = [0, len(points) // 3, 2 * len(points) // 3, len(points) - 1]
    for i in picks:
        point = points[i]
        orbit = steady_state(rigid_model, parameters={P_EFF: point["value"]})  # cold start
        assert orbit.mean_speed == pytest.approx(point["mean_speed"], rel=1e-7), (i, point["value"])
        assert orbit.stable == point["stable"]
        # the self-check of the corrector's point is that of the steady solve's: their balances
        # agree to what their residuals leave (8 pi r times the kinetic energy, selfcheck.py)
        check, cold = point["self_check"], orbit.self_check
        assert check["defect"] == pytest.approx(cold["defect"], rel=1e-5)
        bound = 2 * CYCLE * (check["residual"] + cold["residual"]) * cold["kinetic_energy"]
        assert abs(check["energy_closure"] - cold["energy_closure"]) <= bound, (i, bound)
    assert all(p["converged"] and p["self_check"]["passed"] for p in points)
    assert points[-1]["value"] == 4 * BAR


def test_branch_ends_at_a_point_that_fails_its_self_check(rigid_model, rigid_branch, monkeypatch):
    """With the energy balance held to zero above 3 bar, the branch ends at its first point there:
    recorded as not converged with the check's reason, a warning, and not continued from."""
    def strict_above_3_bar(model, solver, orbit):
        check = selfcheck.check_orbit(model, solver, orbit)
        return dataclasses.replace(check, energy_limit=0.0) if orbit.parameters[P_EFF] > 3 * BAR else check

    monkeypatch.setattr(continuation_module, "check_orbit", strict_above_3_bar)
    with pytest.warns(ConvergenceWarning, match="the branch ends, not continued: self-check failed at"):
        branch = continuation(rigid_model, P_EFF, 2 * BAR, 4 * BAR, max_points=25, progress=False)
    *good, last = branch.points
    assert [p["value"] for p in good] == [p["value"] for p in rigid_branch.points[:len(good)]]
    assert all(p["converged"] for p in good) and good[-1]["value"] <= 3 * BAR < last["value"]
    assert not last["converged"] and "cycle energy balance misses" in last["self_check"]["reason"]
    assert branch.end.startswith(f"self-check failed at {P_EFF} = {last['value']:.6g} (point {len(branch.points)})")
    code, out, err = run_main(["sweep", str(RIGID), "--param", P_EFF, "--start", "2 bar", "--stop", "4 bar",
                               "--max-points", "25", "--no-progress"])
    line = one_line(err, "enginedyn: warning: the branch ends, not continued: self-check failed at", "cycle energy balance")
    assert code == 3, line
    assert json.loads(out)["n_points"] == len(branch.points)


def test_soft_branch_points_match_independent_steady_solves(soft_model, soft_branch):
    branch, orbits = soft_branch
    points = branch.points
    k = _fold_index(branch)
    assert 5 < k < len(points) - 5
    values = [p["value"] for p in points]
    upper, near_fold = 3, k - 2
    lower = next(i for i in range(k, len(points)) if values[i] >= values[k] + 0.3 * BAR)
    assert points[upper]["stable"] and points[near_fold]["stable"]
    assert not points[lower]["stable"]
    assert points[lower]["value"] > points[k]["value"] + 0.2 * BAR  # well up the lower branch
    # upper branch: cold start finds it; near the fold and on the lower branch: warm start from the
    # orbit of a neighbouring branch point (a different parameter value)
    checks = [(upper, None), (near_fold, orbits[near_fold - 1]), (lower, orbits[lower + 1])]
    for i, guess in checks:
        assert guess is None or guess.parameters[P_EFF] != points[i]["value"]
        orbit = steady_state(soft_model, parameters={P_EFF: points[i]["value"]}, guess=guess)
        assert orbit.mean_speed == pytest.approx(points[i]["mean_speed"], rel=1e-7), (i, points[i]["value"])
        assert orbit.stable == points[i]["stable"], i
    # several steady states at one p_eff: the upper and lower branch at the lower point's p_eff
    assert points[lower]["mean_speed"] < 0.9 * np.interp(
        points[lower]["value"], [p["value"] for p in points[k::-1]], [p["mean_speed"] for p in points[k::-1]])


def test_soft_lower_branch_is_the_one_through_the_fold(soft_branch, soft_lower):
    """Every branch point past the fold = the natural continuation (warm-started steady solves in
    0.05 bar steps) from just past the fold, at its p_eff: the branch does not jump."""
    branch, _ = soft_branch
    points = branch.points
    k = _fold_index(branch)
    lower_points = [p for p in points[k + 3:] if p["value"] in soft_lower]
    assert len(lower_points) >= 5
    for p in lower_points:
        orbit = soft_lower[p["value"]]
        assert p["mean_speed"] == pytest.approx(orbit.mean_speed, rel=1e-7), p["value"]
        assert p["stable"] == orbit.stable is False, p["value"]
    assert [s.type for s in branch.special_points] == ["fold"], branch.special_points


# ---------------------------------------------------------------------------------------------
# 2. the located fold = extremum of a densely sampled branch


@pytest.fixture(scope="module")
def dense_soft_branch(soft_model):
    """ds_max = 0.003 (of the 1.3 bar range and the speeds): steps of ~100-300 Pa at the fold."""
    return continuation(soft_model, P_EFF, 5.22 * BAR, 4 * BAR, ds_max=0.003, max_points=150, progress=False)


def test_fold_located_at_extremum_of_dense_branch(dense_soft_branch, soft_branch):
    branch = dense_soft_branch
    points = branch.points
    values = np.array([p["value"] for p in points])
    k = int(np.argmin(values))
    assert 5 < k < len(points) - 5, "the dense branch must pass the fold"
    # one fold (it shows both as the turn of p_eff and as a multiplier through +1)
    assert [s.type for s in branch.special_points] == ["fold"], branch.special_points
    fold = branch.special_points[0]
    assert fold.value == pytest.approx(FOLD_P_EFF, rel=1e-4)
    sampled_min = values[k]
    assert abs(fold.value - sampled_min) <= 1e-4 * sampled_min
    assert fold.value <= sampled_min + 1e-6 * sampled_min  # sampling overestimates the minimum
    # the coarse branch from 6 bar locates the same fold
    coarse = [s for s in soft_branch[0].special_points if s.type == "fold"][0]
    assert coarse.value == pytest.approx(fold.value, rel=1e-5)
    # largest multiplier at the located fold (its note) and at the samples either side
    largest = float(re.search(r"largest multiplier ([0-9.eE+-]+)", fold.note).group(1))
    assert abs(largest - 1.0) < 1e-3
    # stable on one side of the fold, unstable on the other: one change, next to the extremum
    stable = np.array([p["stable"] for p in points])
    changes = np.flatnonzero(stable[1:] != stable[:-1])
    assert changes.size == 1, changes
    j = int(changes[0])  # points[: j + 1] stable, points[j + 1:] unstable
    assert stable[0] and not stable[-1]
    assert k - 1 <= j <= k
    mult = [points[j]["max_multiplier"], points[j + 1]["max_multiplier"]]
    assert mult[0] < 1.0 < mult[1] and max(abs(m - 1.0) for m in mult) < 1e-3
    # the fold's mean speed lies between the last stable and the first unstable sample
    lo, hi = sorted([points[j]["mean_speed"], points[j + 1]["mean_speed"]])
    assert lo - 1e-6 * hi <= fold.mean_speed <= hi + 1e-6 * hi


def test_dense_branch_advances_without_skipping(dense_soft_branch):
    """At ds_max the steps are equal in arclength, and near the fold the arclength is mostly the
    mean speed: no step in mean speed is more than twice its predecessor. (Where the twist moves
    a kink of the gas torque past a mesh boundary, comparing node values on the two meshes index
    by index made the corrector skip 5-7 steps' worth of branch.)"""
    speeds = np.array([p["mean_speed"] for p in dense_soft_branch.points])
    steps = np.abs(np.diff(speeds))[3:]  # from ds_max on
    assert np.all(steps > 0)
    assert float(np.max(steps[1:] / steps[:-1])) < 2.0


# ---------------------------------------------------------------------------------------------
# 3. stability flags confirmed by time marching (the Sommerfeld jump)


def _state(model, orbit, speed_factor: float = 1.0) -> np.ndarray:
    """Model state [theta_1, psi, omega_1, omega_L] at the start of a flexible single-cylinder orbit."""
    assert tuple(model.state_names) == ("theta_1", "psi", "omega_1", "omega_L")
    assert list(orbit.orbit_state_names) == ["theta_1-psi", "omega_1", "omega_L"]
    psi = float(orbit.orbit_s[0])
    twist, omega_1, omega_l = orbit.orbit_y[0]
    return np.array([psi + twist, psi, omega_1 * speed_factor, omega_l * speed_factor])


def test_stability_confirmed_by_time_integration(soft_branch, soft_lower):
    branch, orbits = soft_branch
    assert branch.points[0]["value"] == 6 * BAR
    upper = orbits[0]  # the branch's first point, stable
    lower = soft_lower[6 * BAR]  # followed from the branch's unstable side of the fold
    assert upper.stable and not lower.stable
    assert lower.mean_speed < 0.85 * upper.mean_speed  # two steady states at one p_eff
    model = build_model(load_config(SOFT, {P_EFF: 6 * BAR}))

    # the initial states are on the orbits: unperturbed, both hold their mean speed for a while
    for orbit in (upper, lower):
        run = simulate(model, 0.5, x0=_state(model, orbit), progress=False)
        assert run.mean_speed == pytest.approx(orbit.mean_speed, rel=1e-4)

    duration = 5.0  # ~400 cycles on the upper branch, ~270 on the lower one
    drift = {}
    for name, orbit in (("upper", upper), ("lower", lower)):
        for factor in (1.001, 0.999):
            run = simulate(model, duration, x0=_state(model, orbit, factor), progress=False)
            assert run.summary()["status"] == "ok" and not run.summary()["stalled"]
            drift[name, factor] = run.mean_speed / orbit.mean_speed - 1.0
    # stable: the 0.1 % perturbation decays (slowly: multiplier 0.9994 per cycle)
    assert abs(drift["upper", 1.001]) < 2e-3 and drift["upper", 1.001] > 0
    assert abs(drift["upper", 0.999]) < 2e-3 and drift["upper", 0.999] < 0
    # unstable (multiplier ~1.018): leaves along its unstable manifold, up towards the upper branch
    # when pushed up, down when pushed down (the lower branch separates the basins)
    assert drift["lower", 1.001] > 0.01
    assert drift["lower", 0.999] < -0.01


# ---------------------------------------------------------------------------------------------
# 4. checkpoint / resume


def _count_calls(mp: pytest.MonkeyPatch) -> dict[str, int]:
    calls = {"step": 0, "steady": 0}
    step, steady = branch_tracer.Tracer.step, periodic.steady_state

    def counted_step(self, *args, **kwargs):
        calls["step"] += 1
        return step(self, *args, **kwargs)

    def counted_steady(*args, **kwargs):
        calls["steady"] += 1
        return steady(*args, **kwargs)

    mp.setattr(branch_tracer.Tracer, "step", counted_step)
    mp.setattr(periodic, "steady_state", counted_steady)
    return calls


def test_resume_continues_the_uninterrupted_branch(rigid_model, rigid_branch, tmp_path, monkeypatch):
    calls = _count_calls(monkeypatch)
    full = continuation(rigid_model, P_EFF, 2 * BAR, 4 * BAR, max_points=25, progress=False)
    full_calls = dict(calls)
    assert full.points == rigid_branch.points  # deterministic
    assert len(full.points) > 12

    checkpoint = tmp_path / "branch.json"
    calls.update(step=0, steady=0)
    first = continuation(rigid_model, P_EFF, 2 * BAR, 4 * BAR, max_points=12, checkpoint=checkpoint, progress=False)
    first_calls = dict(calls)
    assert len(first.points) == 12 and first.end == "max points"
    assert checkpoint.exists() and checkpoint.with_suffix(".state.npz").exists()
    assert len(json.loads(checkpoint.read_text())["points"]) == 12

    calls.update(step=0, steady=0)
    resumed = continuation(rigid_model, P_EFF, 2 * BAR, 4 * BAR, max_points=25, checkpoint=checkpoint, resume=True,
                           progress=False)
    assert resumed.end == full.end == "reached stop"
    assert len(resumed.points) == len(full.points)
    for i, (p, q) in enumerate(zip(full.points, resumed.points)):
        assert q["value"] == pytest.approx(p["value"], rel=1e-8), i
        assert q["mean_speed"] == pytest.approx(p["mean_speed"], rel=1e-8), i
        assert q["stable"] == p["stable"], i
    # the first 12 points are not recomputed: the two runs together take the uninterrupted
    # run's continuation steps; the resumed one re-solves only the two checkpointed points
    assert first_calls["step"] + calls["step"] == full_calls["step"]
    assert calls["step"] < full_calls["step"] - 5
    assert calls["steady"] <= 3  # the two checkpointed points, and the landing on the stop value
    # the checkpoint now holds the whole branch
    assert len(json.loads(checkpoint.read_text())["points"]) == len(full.points)

    # resuming a different sweep from it is an input error
    with pytest.raises(InputError, match="resume"):
        continuation(rigid_model, "engine.bore", 0.08, 0.09, max_points=25, checkpoint=checkpoint, resume=True,
                     progress=False)
    with pytest.raises(InputError, match="resume"):
        continuation(rigid_model, P_EFF, 2 * BAR, 5 * BAR, max_points=25, checkpoint=checkpoint, resume=True,
                     progress=False)


# ---------------------------------------------------------------------------------------------
# 5. command line


def _run(argv, cwd=None):
    return run_cli(argv, cwd=cwd)


_one_line = one_line


SWEEP = ["sweep", str(RIGID), "--param", P_EFF, "--start", "2 bar", "--stop", "3 bar"]


def test_cli_sweep_files(tmp_path):
    out, table, png = tmp_path / "branch.json", tmp_path / "branch.csv", tmp_path / "branch.png"
    proc = _run([*SWEEP, "--json", str(out), "--csv", str(table), "--plot", str(png), "--no-progress"])
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["parameter"] == P_EFF
    points = data["points"]
    assert len(points) >= 5
    for point in points:
        assert {"value", "mean_speed", "stable", "speed_min", "speed_max", "twist_max"} <= set(point)
        assert point["speed_min"] <= point["mean_speed"] <= point["speed_max"]
        assert point["stable"] is True
    for special in data["special_points"]:
        assert {"type", "value", "mean_speed"} <= set(special)
        assert special["type"] in {"fold", "period_doubling", "neimark_sacker", "stall"}
    values = np.array([p["value"] for p in points])
    assert values[0] == 2e5 and values[-1] == 3e5
    assert np.all(np.diff(values) > 0)
    assert np.all(np.diff([p["mean_speed"] for p in points]) > 0)  # more gas torque, faster
    # stdout: the summary without the points
    summary = json.loads(proc.stdout)
    assert summary["n_points"] == len(points) and summary["end"] == "reached stop"

    with table.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(points)
    assert {"value", "mean_speed", "stable"} <= set(rows[0])
    for row, point in zip(rows, points):
        assert float(row["value"]) == pytest.approx(point["value"], rel=1e-9)
        assert float(row["mean_speed"]) == pytest.approx(point["mean_speed"], rel=1e-6)

    assert png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # resuming it as a sweep of another key: exit 2, one line
    proc = _run(["sweep", str(RIGID), "--param", "engine.bore", "--start", "80 mm", "--stop", "90 mm",
                 "--json", str(out), "--resume", "--no-progress"])
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, "--resume")


@pytest.mark.parametrize("change, expect", [
    (("--param", "engine.bogus"), "engine.bogus"),
    (("--start", "abc"), "--start"),
    (("--ds-max", "0"), "--ds-max"),
    (("--ds-max", "2"), "--ds-max"),
])
def test_cli_sweep_bad_input(change, expect, tmp_path):
    argv = list(SWEEP)
    if change[0] in argv:
        argv[argv.index(change[0]) + 1] = change[1]
    else:
        argv += list(change)
    proc = _run([*argv, "--no-progress"], cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, expect)
    assert proc.stdout == ""
    assert not any(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------------
# the whole Sommerfeld branch, through the mesh changes of the lower branch


def test_soft_branch_from_8_bar_round_the_fold_and_back(soft_model):
    """8 bar down the stable upper branch, round the fold, back up the unstable lower branch past
    8 bar. On the lower branch the twist grows until the first kink (the flexible mesh's start)
    overtakes regular mesh points, which then wrap to the end of the mesh (between 7.0 and 7.8 bar):
    the branch must go on through that unchanged. Reference: natural continuation of the lower
    branch by warm-started steady solves in 0.05 bar steps gives 666.85-668.03 rad/s from 6.05 to
    7.8 bar, 666.38 rad/s at 8 bar and no fold up to 8.3 bar."""
    branch = continuation(soft_model, P_EFF, 8 * BAR, 4 * BAR, progress=False)
    points = branch.points
    k = _fold_index(branch)
    assert points[0]["mean_speed"] == pytest.approx(1177.36, rel=1e-4)
    assert [s.type for s in branch.special_points] == ["fold"], branch.special_points
    assert branch.special_points[0].value == pytest.approx(FOLD_P_EFF, rel=1e-4)
    assert all(p["stable"] for p in points[:k]) and not any(p["stable"] for p in points[k + 1:])
    values = np.array([p["value"] for p in points])
    assert np.all(np.diff(values[:k + 1]) < 0) and np.all(np.diff(values[k:]) > 0), "p_eff turns once"
    assert branch.end == "returned past start", branch.end
    assert values[-1] > 8 * BAR
    for p in points[k:]:
        if 6.05 * BAR <= p["value"] <= 7.8 * BAR:
            assert 666.5 < p["mean_speed"] < 668.5, p["value"]
    a, b = points[-2], points[-1]  # the two points either side of 8 bar on the lower branch
    at_8_bar = a["mean_speed"] + (8 * BAR - a["value"]) * (b["mean_speed"] - a["mean_speed"]) / (b["value"] - a["value"])
    assert at_8_bar == pytest.approx(666.38, abs=0.1)


def test_branch_ends_where_the_engine_stalls(rigid_model):
    """Rigid engine with the vehicle (gear ratio 1.29) from 1.5 bar down: the branch ends in a stall, where the speed
    dips to zero within the cycle while its mean is still a few rad/s, above the energy balance's
    minimum p_eff (0.7205 bar, Fig. 8a). The stall value is the root of speed_min², which is
    linear in p_eff there: an independent steady solve just above it has speed_min² as predicted
    from the slope between the last two branch points."""
    branch, orbits = _recorded(rigid_model, P_EFF, 1.5 * BAR, 0.5 * BAR, max_points=300)
    assert branch.end == "stall"
    (stall,) = [s for s in branch.special_points if s.type == "stall"]
    last, before = branch.points[-1], branch.points[-2]
    assert 0.7205 * BAR < stall.value < last["value"] < before["value"]
    assert last["value"] - stall.value < 1e-4 * stall.value
    assert last["speed_min"] < 0.1 * last["mean_speed"]
    slope = (before["speed_min"] ** 2 - last["speed_min"] ** 2) / (before["value"] - last["value"])
    above = stall.value + 2 * (last["value"] - stall.value) + 0.5  # [Pa] beyond the last point
    orbit = steady_state(rigid_model, parameters={P_EFF: above}, guess=orbits[-1])
    assert orbit.speed_min ** 2 == pytest.approx(slope * (above - stall.value), rel=0.05)


SOFT_PD = ROOT / "configs" / "single_cylinder_soft_coupling_low_damping.yaml"


def _nearest(branch: Branch, value: float, mean_speed: float | None = None, window: float = 2.0) -> int:
    """Index of the branch point nearest ``value`` (among those within ``window`` [rad/s] of
    ``mean_speed``, where several steady states share the parameter value)."""
    return int(np.argmin([abs(p["value"] - value) + (0.0 if mean_speed is None or abs(p["mean_speed"] - mean_speed) <= window
                                                      else math.inf) for p in branch.points]))


@pytest.fixture(scope="module")
def pd_branch():
    model = build_model(load_config(SOFT_PD))
    branch, orbits = _recorded(model, P_EFF, 8 * BAR, 9.5 * BAR)
    return model, branch, orbits


def test_period_doublings_located_to_1e6(pd_branch):
    """Parametric resonance at four times the shaft frequency: a real multiplier passes -1 and
    comes back; independent steady solves 1e-6 (relative) either side of each located value lie
    on either side of -1, and the branch points between the two are unstable, those outside stable."""
    model, branch, orbits = pd_branch
    assert branch.end == "reached stop"
    pds = [s for s in branch.special_points if s.type == "period_doubling"]
    assert [s.type for s in branch.special_points] == ["period_doubling"] * 2
    lo, hi = sorted(s.value for s in pds)
    assert 8.4 * BAR < lo < hi < 8.8 * BAR
    for value, entering in ((lo, True), (hi, False)):
        k = _nearest(branch, value)
        sides = []
        for rel in (-1e-6, 1e-6):
            orbit = steady_state(model, parameters={P_EFF: value * (1 + rel)}, guess=orbits[k])
            mu = np.asarray(orbit.floquet_multipliers)
            sides.append(float(np.min(mu[np.abs(mu.imag) < 1e-9].real)))
        inside_first = sides[0] > -1.0 > sides[1]
        assert inside_first if entering else sides[0] < -1.0 < sides[1], (value, sides)
        assert all(abs(m + 1.0) < 1e-4 for m in sides)
    for p in branch.points:
        assert p["stable"] == (not lo < p["value"] < hi), p["value"]


def _alternating_part(model, orbit, cycles: int = 60) -> np.ndarray:
    """The part of a small twist perturbation's response that changes sign from one cycle to the
    next, from CVODES (stroboscopic samples, once per period)."""
    twist, period = orbit.orbit_y[0][0], orbit.period
    x0 = _state(model, orbit)
    x0[0] += 1e-4  # theta_1: a 0.1 mrad twist
    run = simulate(model, cycles * period, x0=x0, dt=period / 200, progress=False)
    t = np.asarray(run.t)
    dev = np.interp(np.arange(cycles) * period, t, np.asarray(run.states["theta_1"]) - np.asarray(run.states["psi"])) - twist
    return dev[1:-1] - 0.5 * (dev[:-2] + dev[2:])


def test_period_doubling_confirmed_by_time_integration(pd_branch):
    """Between the two period doublings a twist perturbation grows, alternating in sign from one
    cycle to the next, at the rate of the multiplier beyond -1; below them it dies away (there
    the multipliers near -1 are a complex pair, so the alternation beats)."""
    model, branch, orbits = pd_branch
    for value, grows in ((8.6 * BAR, True), (8.3 * BAR, False)):
        k = _nearest(branch, value)
        orbit = steady_state(model, parameters={P_EFF: value}, guess=orbits[k])
        mu = np.asarray(orbit.floquet_multipliers)
        part = _alternating_part(build_model(load_config(SOFT_PD, {P_EFF: value})), orbit)
        if grows:
            assert not orbit.stable
            assert np.all(np.sign(part[1:]) != np.sign(part[:-1]))  # a motion that repeats every two cycles
            rate = (abs(part[-1]) / abs(part[10])) ** (1.0 / (part.size - 11))
            assert rate == pytest.approx(float(np.max(np.abs(mu[mu.real < 0]))), rel=3e-3)
            assert rate > 1.01
        else:
            assert orbit.stable
            assert np.max(np.abs(part[-10:])) < 0.6 * np.max(np.abs(part[:10]))


def test_cli_sweep_whose_corrector_fails_exits_3_and_writes_the_branch(tmp_path, monkeypatch):
    """A branch whose corrector fails before the stop is a solver failure: exit 3, the reason on
    stderr, the points found so far written."""
    real, calls = branch_tracer.Tracer.step, []

    def failing_after_two(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs) if len(calls) <= 2 else None

    monkeypatch.setattr(branch_tracer.Tracer, "step", failing_after_two)
    out = tmp_path / "branch.json"
    code, stdout, stderr = run_main([*SWEEP, "--json", str(out), "--no-progress"])
    assert code == 3
    one_line(stderr, "corrector failed at operating_point.mean_effective_pressure")
    data = json.loads(out.read_text())
    assert len(data["points"]) == 3 and data["end"].startswith("corrector failed")
    assert json.loads(stdout)["n_points"] == 3
