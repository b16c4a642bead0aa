"""The self-check of converged results (docs/reliability.md): the collocation equations re-evaluated
from the reported orbit, the cycle energy balance, and an identification's residuals against
the noise. It passes on the bundled configs' steady states and fails, with its reason, on
corrupted ones."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers import periodic, selfcheck
from enginedyn.solvers.identify import identify_misfire
from tests.cli_helpers import one_line, run_main

CONFIGS = ["four_cylinder_rigid.yaml", "four_cylinder_flexible.yaml", "single_cylinder_soft_coupling.yaml"]


@pytest.fixture(scope="module", params=CONFIGS)
def solved(request):
    model = build_model(load_config(request.param))
    return model, steady_state(model)


def test_check_passes_and_energy_closes(solved):
    model, orbit = solved
    check = orbit.self_check
    assert orbit.converged and check["passed"] and orbit.route == "cold start"
    assert check["residual"] < 1e-11  # the re-evaluated collocation equations, scaled as the solver's
    assert abs(check["energy_closure"]) < 1e-7  # measured 2e-9 .. 2e-8
    assert check["energy_limit"] < 1e-3  # the work of the defect between the collocation points
    # the indicated work of a periodic orbit is p_eff V_d sum_j (1 - m_j) exactly (each throw turns 720 deg)
    assert check["indicated_work_j"] == pytest.approx(model.energy_balance().drive * 4 * np.pi, rel=1e-9)
    assert check["load_work_j"] > 0 and check["dissipated_j"] > 0


def test_perturbed_nodes_fail_the_residual_check(solved):
    model, orbit = solved
    nodes = np.array(orbit.node_values)
    nodes[3, 2, -1] *= 1 + 1e-6  # one speed node, by a millionth
    corrupt = dataclasses.replace(orbit, node_values=nodes, self_check={})
    checked = periodic.checked(model, periodic.steady_solver(model), corrupt)
    assert not checked.converged
    assert checked.status.startswith("self-check failed: collocation residual")
    assert checked.self_check["residual"] > 1e3 * orbit.self_check["residual"]


def test_misstated_damping_fails_the_check(solved):
    """The orbit reported with every damper 1 % stronger than those it was solved for: the
    dissipation it implies grows by 1 %, the balance misses by exactly that, and the orbit
    no longer solves the equations it claims."""
    model, orbit = solved
    dampers = [k for k in orbit.parameters if k in ("load.damping", "engine.cylinder_damping")
               or k.startswith("crankshaft.") and "damping" in k]
    claimed = dict(orbit.parameters, **{k: orbit.parameters[k] * 1.01 for k in dampers})
    check = selfcheck.check_orbit(model, periodic.steady_solver(model), dataclasses.replace(orbit, parameters=claimed))
    assert not check.passed and check.reason.startswith("collocation residual")
    expected = orbit.self_check["energy_closure"] - 0.01 * orbit.self_check["dissipated_j"] / orbit.self_check["indicated_work_j"]
    assert check.work.closure == pytest.approx(expected, rel=1e-6)


def test_failed_check_is_exit_3(monkeypatch, tmp_path):
    monkeypatch.setattr(selfcheck, "ENERGY_FLOOR", 0.0)
    monkeypatch.setattr(selfcheck, "ENERGY_FACTOR", 0.0)  # no closure is that exact
    code, out, err = run_main(["steady", "four_cylinder_rigid.yaml", "--json", str(tmp_path / "s.json")])
    line = one_line(err, "steady state not confirmed: self-check failed: cycle energy balance misses")
    assert code == 3, line
    assert '"converged": false' in out


def test_identification_of_the_wrong_engine_fails_its_check():
    """A trace of the idle engine fitted with its config passes; fitted with a flywheel 1.3 times
    heavier, no misfire levels explain the speed ripple: not converged, with the noise ratio."""
    config = load_config("four_cylinder_rigid_idle.yaml")
    orbit = steady_state(config)
    trace = validate_trace(synthetic_trace(orbit, cycles=4, noise_rel=3e-4, tooth_error_deg=0.02, seed=3))
    good = identify_misfire(config, trace, tooth_error_deg=0.02)
    assert good.converged and not good.status.startswith("self-check")
    inertia = config.load.flywheel_inertia
    wrong = identify_misfire(config.with_overrides({"load.flywheel_inertia": 1.3 * inertia}), trace,
                             tooth_error_deg=0.02, on_failure="ignore")
    assert not wrong.converged
    assert wrong.status.startswith("self-check failed: the cycle-mean residuals are")
    assert wrong.residual_rms > 10 * good.residual_rms
