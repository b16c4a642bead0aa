"""The period-2 branch at a period doubling (docs/continuation.md, "Branch switching") checked
independently.

The low-damping soft coupling on 32 intervals: its branch in p_eff has a period doubling at
8.483 bar. The switched branch starts there on the kernel of the doubled orbit (the Floquet
eigenvector for -1, its sign flipped on the second cycle); its 1440 deg orbit at 8.66 bar is
checked against CVODES: one march over its period from its start state closes, and a long march
from the unstable period-1 orbit there settles on it. The period-1 orbits continued over two
cycles have a branch point (not a fold) at the period doubling. The period doubling continued
in the shaft damping lands on the one of a sweep at the other damping.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from enginedyn import (build_model, continuation, continue_special_point, load_config, simulate, steady_state,
                       switch_branch)
from enginedyn.physics.cycle import CYCLE
from enginedyn.solvers import branch_switch
from enginedyn.solvers.branch_tracer import Tracer
from enginedyn.solvers.orbit import WarmStart

from tests.cli_helpers import one_line, run_main

from .test_continuation import BAR, P_EFF, SOFT, SOFT_PD, _recorded, _state

OVERRIDES = {"solver.intervals": 32}
ZETA = "crankshaft.output_damping_ratio"
STOP = 8.66 * BAR


@pytest.fixture(scope="module")
def model():
    return build_model(load_config(SOFT_PD, OVERRIDES))


@pytest.fixture(scope="module")
def base(model):
    branch, orbits = _recorded(model, P_EFF, 8 * BAR, 9.5 * BAR)
    assert [s.type for s in branch.special_points] == ["period_doubling"] * 2
    return branch, orbits


@pytest.fixture(scope="module")
def period2(model, base):
    """The period-2 branch from the first period doubling to 8.66 bar, with every point's orbit."""
    return _recorded(model, base[0], 1, run=switch_branch, stop=STOP)


def test_switch_starts_on_the_flip_eigenvector(model, base, period2):
    """The first point is the period doubling, its 1440 deg orbit the period-1 one twice (a
    multiplier +1, the square of -1); the kernel vector there changes sign from one cycle to the
    next (x(4 pi) = -x(0)); the branch then leaves it with a growing difference between
    consecutive cycles, to the stop."""
    branch, orbits = period2
    flip = base[0].special_points[0]
    assert branch.cycles == 2 and branch.end == "reached stop"
    first = branch.points[0]
    assert first["value"] == flip.value and first["cycle_difference"] < 1e-8
    assert np.min(np.abs(np.asarray(orbits[0].floquet_multipliers) - 1.0)) < 1e-5
    nearest = int(np.argmin([abs(p["value"] - flip.value) for p in base[0].points]))
    one = steady_state(model, parameters={P_EFF: flip.value}, guess=base[1][nearest])
    tracer = Tracer(model, P_EFF, flip.value, STOP, 2)
    v, t_u = branch_switch.kernel_vector(tracer, branch_switch.repeated_point(tracer, one))
    half = v.size // 2
    assert t_u == 0.0
    assert np.max(np.abs(v[half:] + v[:half])) < 1e-6 * np.max(np.abs(v))
    diffs = [p["cycle_difference"] for p in branch.points]
    assert all(b > a for a, b in zip(diffs[:-1], diffs[1:]))
    assert branch.points[-1]["value"] == STOP


def test_period_two_orbit_closes_under_cvodes(model, period2):
    """CVODES from the 1440 deg orbit's start state: after one engine cycle the state differs
    (the period-2 motion), after two it is back, in the orbit's period."""
    branch, orbits = period2
    orbit = orbits[-1]
    m = build_model(load_config(SOFT_PD, {**OVERRIDES, P_EFF: STOP}))
    x0 = _state(m, orbit)
    run = simulate(m, 1.01 * orbit.period, x0=x0, dt=orbit.period / 4000, progress=False)
    t, psi = np.asarray(run.t), np.asarray(run.states["psi"])
    omega = np.asarray(run.states["omega_L"])
    t_end = float(np.interp(psi[0] + 2 * CYCLE, psi, t))
    assert t_end == pytest.approx(orbit.period, rel=1e-7)
    one, two = (float(np.interp(psi[0] + k * CYCLE, psi, omega)) for k in (1, 2))
    assert abs(two / x0[-1] - 1) < 1e-7
    assert abs(one - x0[-1]) > 0.1


def test_long_march_from_the_period_one_orbit_settles_on_it(model, period2):
    """From the unstable period-1 orbit at 8.66 bar (multiplier -1.02) a twist perturbation grows
    until the motion settles on the period-2 orbit: after 1100 cycles the march's mean speed over
    two cycles and its largest speed difference between consecutive cycles are the branch's."""
    branch, _ = period2
    last = branch.points[-1]
    m = build_model(load_config(SOFT_PD, {**OVERRIDES, P_EFF: STOP}))
    one = steady_state(m)
    assert not one.stable and abs(one.mean_speed / last["mean_speed"] - 1) > 0.01
    x0 = _state(m, one)
    x0[0] += 1e-2
    run = simulate(m, 1100 * one.period, x0=x0, dt=one.period / 4, rtol=1e-8, atol=1e-6, progress=False)
    end = np.array([run.states[name][-1] for name in m.state_names])
    fine = simulate(m, 4.2 * one.period, x0=end, dt=one.period / 4000, progress=False)
    t, psi, omega = (np.asarray(x) for x in (fine.t, fine.states["psi"], fine.states["omega_L"]))
    s = psi[0] + np.linspace(0.0, CYCLE, 4000)
    difference = float(np.max(np.abs(np.interp(s + CYCLE, psi, omega) - np.interp(s, psi, omega))))
    mean_speed = 2 * CYCLE / (float(np.interp(psi[0] + 2 * CYCLE, psi, t)) - t[0])
    assert mean_speed == pytest.approx(last["mean_speed"], rel=3e-5)
    assert difference == pytest.approx(last["cycle_difference"], rel=0.01)
    assert last["stable"]


def test_cli_sweep_switch(base, tmp_path):
    """``sweep --from-branch F --switch N``: the period-2 branch's files, its start at the period
    doubling, ``--resume`` continuing it; a point that is no period doubling, or a missing flag,
    is one line and exit 2.
    ``sweep2 --point N`` on the period doubling: a period-doubling curve."""
    source = tmp_path / "branch.json"
    base[0].save(source)
    out = tmp_path / "p2.json"
    common = ["sweep", str(SOFT_PD), "--set", "solver.intervals=32", "--from-branch", str(source), "--no-progress"]
    code, stdout, _ = run_main([*common, "--switch", "1", "--max-points", "3", "--json", str(out),
                                "--csv", str(tmp_path / "p2.csv")])
    assert code == 0 and json.loads(stdout)["cycles"] == 2
    saved = json.loads(out.read_text())
    assert saved["cycles"] == 2 and len(saved["points"]) == 3
    assert saved["start"] == base[0].special_points[0].value == saved["points"][0]["value"]
    with open(tmp_path / "p2.csv") as f:
        assert len(list(csv.DictReader(f))) == 3
    code, _, _ = run_main([*common, "--switch", "1", "--max-points", "4", "--json", str(out), "--resume"])
    resumed = json.loads(out.read_text())
    assert code == 0 and resumed["cycles"] == 2 and len(resumed["points"]) == 4
    assert resumed["points"][:3] == saved["points"]
    assert resumed["points"][3]["cycle_difference"] > saved["points"][2]["cycle_difference"]
    for args, expect in ((["--switch", "3"], "--switch 3: the branch has 2 special point(s)"),
                         (["--switch", "1", "--param", P_EFF], "--param/--start: not with --switch")):
        code, _, err = run_main([*common, *args])
        assert code == 2
        one_line(err, expect)
    code, stdout, _ = run_main(["sweep2", str(SOFT_PD), "--set", "solver.intervals=32", "--from-branch", str(source),
                                "--point", "1", "--param2", ZETA, "--start2", "0.005", "--stop2", "0.0051",
                                "--no-progress"])
    assert code == 0 and json.loads(stdout)["kind"] == "period_doubling"
    code, _, err = run_main(["sweep", str(SOFT_PD), "--switch", "1"])
    assert code == 2
    one_line(err, "--from-branch and --switch: each needs the other")


@pytest.fixture(scope="module")
def doubled(model, base):
    """The period-1 orbits from 8.44 to 8.54 bar continued as 1440 deg orbits (each twice)."""
    one = steady_state(model, parameters={P_EFF: 8.44 * BAR}, guess=base[1][0])
    mesh = np.asarray(one.mesh)
    guess = WarmStart(mesh=np.concatenate([mesh[:-1], mesh + CYCLE]), degree=one.degree,
                      node_values=np.concatenate([np.asarray(one.node_values)] * 2))
    return continuation(model, P_EFF, 8.44 * BAR, 8.54 * BAR, cycles=2, guess=guess, progress=False)


def test_branch_point_of_the_doubled_orbit_is_the_period_doubling(base, doubled):
    """The period-1 orbits continued as 1440 deg orbits (each twice): at the period doubling their
    multiplier -1 is +1 over two cycles, and the period-2 branch crosses there (a pitchfork)
    while p_eff does not turn. It is reported as a branch point, not a fold, at the period
    doubling's value located on the period-1 branch by -det(I + M) (to 1e-6)."""
    flip = base[0].special_points[0]
    assert doubled.end == "reached stop"
    assert max(p["cycle_difference"] for p in doubled.points) < 1e-6  # still the period-1 orbits
    assert [s.type for s in doubled.special_points] == ["branch_point"]
    assert doubled.special_points[0].value == pytest.approx(flip.value, rel=1e-6)


def test_switch_at_the_branch_point_lands_on_the_period_two_branch(model, doubled, period2):
    """Switched at the branch point of the doubled orbits (the direction in the null space of
    [G_w G_u] orthogonal to the branch's secant), the new branch is the period-2 branch that the
    switch at the period doubling of the period-1 branch found: its mean speed at the same p_eff
    to 1e-6 (interpolated between that branch's points), consecutive cycles apart."""
    other = switch_branch(model, doubled, 1, stop=8.56 * BAR, max_points=6, progress=False)
    assert other.cycles == 2 and len(other.points) == 6
    values = np.array([p["value"] for p in period2[0].points])
    speeds = np.array([p["mean_speed"] for p in period2[0].points])
    for p in other.points[1:]:
        assert values[0] < p["value"] < values[-1]
        assert p["mean_speed"] == pytest.approx(np.interp(p["value"], values, speeds), rel=1e-6)
    assert other.points[-1]["cycle_difference"] > 0.1


def test_period_doubling_curve_in_the_shaft_damping(model, base):
    """The period doubling at 8.483 bar (zeta0 = 0.005) continued in zeta0 up to the soft
    coupling's 0.01: at every point a multiplier lies at -1 (to 1e-8), the curve starts on the
    branch's period doubling and ends on the one an independent sweep of the zeta0 = 0.01 config
    locates, each to 1e-6 relative; its orbits are stable apart from the -1."""
    curve = continue_special_point(model, base[0], 1, ZETA, 0.005, 0.01, progress=False)
    assert curve.kind == "period_doubling" and curve.end == "reached stop2"
    for p in curve.points:
        mu = np.array([complex(*m) for m in p["floquet_multipliers"]])
        assert np.min(np.abs(mu + 1.0)) < 1e-8
        assert p["stable"]
    soft, _ = _recorded(build_model(load_config(SOFT, OVERRIDES)), P_EFF, 8 * BAR, 9.0 * BAR)
    first, last = curve.points[0], curve.points[-1]
    assert (first["value2"], last["value2"]) == (0.005, 0.01)
    assert first["value"] == pytest.approx(base[0].special_points[0].value, rel=1e-6)
    assert last["value"] == pytest.approx(soft.special_points[0].value, rel=1e-6)
    assert soft.special_points[0].type == "period_doubling"
    assert last["value"] - first["value"] > 2e3  # the curve moves by far more than the tolerance
