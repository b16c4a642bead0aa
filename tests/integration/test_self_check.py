"""The self-check of converged results (docs/reliability.md): the collocation equations re-evaluated
from the reported orbit, the cycle energy balance, and an identification's residuals against
the noise. It passes on the bundled configs' steady states and fails, with its reason, on
corrupted ones and on orbits a little off the right one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.data import bundled_configs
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
    assert abs(check["energy_closure"]) < 0.2 * check["defect"] ** 2  # measured 0.016 .. 0.13 times
    assert check["energy_limit"] < 2e-6  # ten times the squared work of the defect between the collocation points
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


def _claimed_damping(orbit, error: float) -> dict:
    """The orbit's parameters with every damper stronger by the fraction ``error``."""
    dampers = [k for k in orbit.parameters if k in ("load.damping", "engine.cylinder_damping")
               or k.startswith("crankshaft.") and "damping" in k]
    return dict(orbit.parameters, **{k: orbit.parameters[k] * (1 + error) for k in dampers})


def test_misstated_damping_fails_the_check(solved):
    """The orbit reported with every damper 1 % stronger than those it was solved for: the
    dissipation it implies grows by 1 %, the balance misses by exactly that, and the orbit
    no longer solves the equations it claims."""
    model, orbit = solved
    check = selfcheck.check_orbit(model, periodic.steady_solver(model),
                                  dataclasses.replace(orbit, parameters=_claimed_damping(orbit, 0.01)))
    assert not check.passed and check.reason.startswith("collocation residual")
    assert "cycle energy balance misses" in check.reason
    expected = orbit.self_check["energy_closure"] - 0.01 * orbit.self_check["dissipated_j"] / orbit.self_check["indicated_work_j"]
    assert check.work.closure == pytest.approx(expected, rel=1e-6)


def test_damping_off_by_half_the_defect_fails_the_energy_balance(solved):
    """An orbit solved with every damper a little weaker than the config's, checked against the
    config: the damping error chosen to move the balance by half the work of the defect, which a
    limit of the defect's work would let pass, fails the balance's limit (ten times its square)."""
    model, orbit = solved
    check = orbit.self_check
    error = 0.5 * check["defect"] * check["indicated_work_j"] / check["dissipated_j"]
    weaker = steady_state(model, parameters=_claimed_damping(orbit, -error / (1 + error)), guess=orbit)
    wrong = selfcheck.check_orbit(model, periodic.steady_solver(model),
                                  dataclasses.replace(weaker, parameters=orbit.parameters))
    assert not wrong.passed and "cycle energy balance misses" in wrong.reason
    assert wrong.energy_limit < abs(wrong.work.closure) < wrong.defect
    assert wrong.work.closure == pytest.approx(-0.5 * check["defect"], rel=0.05)


def test_scaled_speeds_fail_the_energy_balance(solved):
    """Every speed of the converged orbit 1e-5 larger: the load and the dampers take more power
    than the gas torques give, by more than the limit and less than the work of the defect."""
    model, orbit = solved
    nodes = np.array(orbit.node_values)
    speeds = np.array([not name.startswith("theta") for name in orbit.orbit_state_names])
    nodes[..., speeds] *= 1 + 1e-5
    check = selfcheck.check_orbit(model, periodic.steady_solver(model), dataclasses.replace(orbit, node_values=nodes))
    assert not check.passed and "cycle energy balance misses" in check.reason
    assert check.energy_limit < abs(check.work.closure) < check.defect


def test_a_stack_of_orbits_is_checked_as_each_alone(solved):
    """An engine map checks the states of a row together (one mapped evaluation for all): the
    stack of the orbit, the same with every damper claimed 1 % stronger and with one speed node
    off by a millionth gives each orbit's own check, extremes and Floquet multipliers."""
    from enginedyn.solvers import condensation

    model, orbit = solved
    solver = periodic.steady_solver(model)
    nodes = np.array(orbit.node_values)
    nodes[3, 2, -1] *= 1 + 1e-6
    others = [dataclasses.replace(orbit, parameters=_claimed_damping(orbit, 0.01)),
              dataclasses.replace(orbit, node_values=nodes)]
    stack = [orbit, *others]
    p = np.array([[o.parameters[name] for name in model.parameter_names] for o in stack])
    checks = selfcheck.check_stack(model, solver, np.array([o.mesh for o in stack]),
                                   np.array([o.node_values for o in stack]), orbit.degree, p)
    assert [c.passed for c in checks] == [True, False, False]
    for o, check in zip(stack, checks):
        alone = selfcheck.check_orbit(model, solver, o)
        assert check.residual == pytest.approx(alone.residual, rel=1e-12)
        assert check.work.closure == pytest.approx(alone.work.closure, rel=1e-9, abs=1e-15)
        assert check.energy_limit == pytest.approx(alone.energy_limit, rel=1e-12)
    # extremes: the orbit and one whose speeds carry a bump of 1 % of the speed over an interval
    bumped = np.array(orbit.node_values)
    bumped[5, :, -1] *= 1.01
    found = periodic.stack_speed_and_twist_extremes(model, solver.colloc.scheme, np.array([orbit.node_values, bumped]))
    assert found[0] == pytest.approx([orbit.speed_min, orbit.speed_max, orbit.twist_max], rel=1e-14)
    assert found[1] == pytest.approx(periodic.speed_and_twist_extremes(model, solver.colloc.scheme, bumped), rel=1e-14)
    assert found[1, 1] > 1.005 * orbit.speed_max
    transfers = []
    for values in (orbit.node_values, bumped):
        system = periodic.evaluate_system(solver, *solver.scaled(np.asarray(values), p[0], np.asarray(orbit.mesh)))
        transfers.append(condensation.Condensation(system.j_res, system.j_end, solver.colloc.ny).transfer)
    both = condensation.multipliers(np.array(transfers))
    assert np.abs(both[0]) == pytest.approx(np.abs(orbit.floquet_multipliers), rel=1e-12)
    assert both[1] == pytest.approx(condensation.multipliers(transfers[1]), rel=1e-12)


#: Bundled configs whose cold starts fail (the shaft of Fig. 4 in resonance): their fallback takes
#: seconds; ``scripts/reliability.py --configs`` checks them too.
NEED_FALLBACK = ("fig4_two_dof_eps005.yaml", "fig6_two_dof_eps024_fig4_shaft.yaml")


@pytest.mark.parametrize("name", [n for n in bundled_configs() if n not in NEED_FALLBACK])
def test_every_bundled_config_passes(name):
    """The steady state of every bundled config passes its check, its balance closing well within
    the limit of ten times the squared work of the defect (measured 0.003 to 0.31 times it)."""
    orbit = steady_state(load_config(name), fallback=False)
    check = orbit.self_check
    assert check["passed"], check["reason"]
    assert abs(check["energy_closure"]) < 0.5 * check["defect"] ** 2


def test_failed_check_is_exit_3(monkeypatch, tmp_path):
    """With the limit left to the residual's part alone, the discretisation error of the balance
    on 16 intervals (9e-5) fails the check."""
    monkeypatch.setattr(selfcheck, "ENERGY_FACTOR", 0.0)
    code, out, err = run_main(["steady", "four_cylinder_rigid.yaml", "--set", "solver.intervals=16", "--no-fallback",
                               "--json", str(tmp_path / "s.json")])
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
