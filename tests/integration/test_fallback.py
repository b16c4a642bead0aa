"""What a failed steady solve reports (docs/reliability.md): the march from the best iterate, and
the route in the command line's JSON."""

from __future__ import annotations

import json

import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.solvers import fallback
from tests.cli_helpers import run_main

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
