"""What a failed steady solve reports (docs/reliability.md): the march from the best iterate, and
the route in the command line's JSON."""

from __future__ import annotations

import json
import time

import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.solvers import fallback
from tests.cli_helpers import one_line, run_main

P_EFF = "operating_point.mean_effective_pressure"


@pytest.fixture(scope="module")
def idle():
    model = build_model(load_config("four_cylinder_rigid_idle.yaml"))
    return model, steady_state(model)


def test_march_from_a_steady_state_settles(idle):
    model, orbit = idle
    outcome, sentence, history = fallback.march(model, model.p0, orbit)
    assert outcome == "settles", sentence
    assert history.mean_speed == pytest.approx(orbit.mean_speed, rel=1e-5)


def test_march_below_the_minimum_p_eff_stalls(idle):
    """At 90 % of the p_eff the constant load torque needs (Eq. 19), the march stalls and says so."""
    model, orbit = idle
    minimum = model.energy_balance().minimum_p_eff
    p = model.parameters({P_EFF: 0.9 * minimum})
    outcome, sentence, _ = fallback.march(model, p, orbit)
    assert outcome == "stalls"
    assert f"{minimum:.6g} Pa" in sentence


def test_route_in_the_json(tmp_path):
    code, out, _ = run_main(["steady", "four_cylinder_rigid_idle.yaml"])
    assert code == 0 and json.loads(out)["route"] == "cold start"
    code, out, _ = run_main(["steady", "four_cylinder_rigid_idle.yaml", "--json", str(tmp_path / "a.json")])
    code, out, _ = run_main(["steady", "four_cylinder_rigid_idle.yaml", "--from", str(tmp_path / "a.json")])
    assert code == 0 and json.loads(out)["route"] == "warm start"


def test_march_past_its_deadline_is_unfinished(idle):
    model, orbit = idle
    outcome, sentence, history = fallback.march(model, model.p0, orbit, deadline=time.perf_counter())
    assert outcome == "unfinished" and history is None
    assert sentence.endswith("stopped by the time limit after 0 cycles")


def test_fallback_time_limit_is_exit_3_with_the_best_iterate(tmp_path):
    """A cold start held to one Newton step and one IPOPT iteration, to a tolerance below rounding,
    fails; with a fallback time limit of a microsecond no route is tried: exit 3, the route
    ``none: time limit`` and the limit in the message."""
    argv = ["steady", "four_cylinder_rigid_idle.yaml", "--set", "solver.max_iterations=1", "--set", "solver.tolerance=1e-20",
            "--fallback-time-limit", "1e-6"]
    code, out, err = run_main(argv)
    result = json.loads(out)
    assert code == 3 and not result["converged"] and result["route"] == "none: time limit"
    line = one_line(err, "the fallback stopped at its time limit of 1e-06 s (solver.fallback_time_limit)")
    assert "0 routes tried" in line and result["newton_steps"] == result["ipopt_iterations"] == 1
    assert result["iterations"] == 2
    code, out, err = run_main(argv[:-2] + ["--set", "solver.fallback_time_limit=1e-6", "--no-fallback"])
    assert code == 3 and json.loads(out)["route"] == "cold start"


@pytest.mark.parametrize("value", ["0", "-5", "'ten'"])
def test_bad_fallback_time_limit_is_one_line(value):
    code, _, err = run_main(["steady", "four_cylinder_rigid_idle.yaml", "--fallback-time-limit", value])
    assert code == 2
    one_line(err, "--fallback-time-limit")
