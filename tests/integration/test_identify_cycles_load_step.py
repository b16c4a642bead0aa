"""identify --per-cycle --load-model step: a load step fitted next to the per-cycle levels, on a
trace of ``simulate --load-step`` (CVODES) of the single-cylinder bench engine."""

import json

import numpy as np
import pandas as pd
import pytest

import enginedyn
from enginedyn.io.traces import validate_trace
from enginedyn.physics.cycle import CYCLE
from enginedyn.sensors import transient_trace
from enginedyn.solvers.transient_fit import identify_cycles
from tests.cli_helpers import run_main
from tests.configs import CONFIGS

BENCH = CONFIGS / "single_cylinder_bench_generator.yaml"
CYCLES = 4  # the trace to 200 deg past the start of cycle 4: cycles 1..3 complete
NOISE = 1e-3


def _trace(model, speed: float, seed: int, **transient):
    """A noisy trace of ``simulate`` from ``speed`` [rad/s] (``transient``: its load step) to 200 deg into cycle CYCLES."""
    history = enginedyn.simulate(model, (CYCLES + 1) * CYCLE / speed * 1.2, dt=1e-4, progress=False,
                                 initial_speed=speed, **transient)
    columns = transient_trace(history, noise_rel=NOISE, tooth_error_deg=0.0, seed=seed)
    keep = columns["crank_angle_deg"] <= 720.0 * CYCLES + 200.0
    return validate_trace({k: columns[k][keep] for k in ("crank_angle_deg", "speed_rad_s", "time_s")}, "transient")


@pytest.fixture(scope="module")
def stepped():
    """The bench engine from its steady speed, the load torque 4.2 -> 5.04 N m after 1.5 cycles; a noisy trace."""
    model = enginedyn.build_model(enginedyn.load_config(BENCH))
    speed = enginedyn.steady_state(model).mean_speed
    load = model.derived(model.p0)["load_constant"]
    step = (1.5 * CYCLE / speed, 1.2 * load)
    return model, load, step, _trace(model, speed, 3, load_step=step)


@pytest.fixture(scope="module")
def step_fit(stepped):
    model, _, _, trace = stepped
    return identify_cycles(model, trace, tooth_error_deg=0.0, load_model="step")


def test_step_and_levels_within_their_intervals(stepped, step_fit):
    _, load, (t_step, after), trace = stepped
    result = step_fit
    assert result.converged and result.load_model == "step"
    step = result.load_step
    lo, hi = step["time_s"]["ci95"]
    # the angles whose fit lies within the chi^2(1) 95 % level of the best: here about two cycles
    # (a step in a cycle and a shift of that cycle's level both change its work), inside the trace
    assert trace.time_s[0] <= lo < t_step < hi <= trace.time_s[-1] and hi - lo < 3 * CYCLE / np.mean(trace.speed_rad_s)
    lo, hi = step["torque"]["ci95"]
    assert lo < after < hi
    lo, hi = result.load_torque_ci95
    assert lo < load < hi
    lo, hi = step["change"]["ci95"]
    assert lo < after - load < hi and lo > 0  # the step is found, not only bounded
    # every cylinder fired at the config's level: each level within 3 of its standard deviations
    # (the 95 % intervals of all three hold the truth in 86 % of traces only)
    ci = np.array([c["misfire_ci95"] for c in result.cycles])
    std = (ci[..., 1] - ci[..., 0]) / (2 * 1.959964)
    assert np.all(np.abs(result.levels()) < 3 * std)
    assert result.misfires() == []


def test_constant_load_misses_the_step(stepped):
    """The same trace fitted with one load torque: it lies between the two, outside its own
    interval of either (the step is what the model lacks)."""
    model, load, (_, after), trace = stepped
    result = identify_cycles(model, trace, tooth_error_deg=0.0)
    lo, hi = result.load_torque_ci95
    assert result.load_step is None and load < result.load_torque < after
    assert not lo < load < hi and not lo < after < hi


@pytest.fixture(scope="module")
def steady(stepped):
    """A noisy trace of the bench engine from its steady speed, the load constant."""
    model = stepped[0]
    return _trace(model, enginedyn.steady_state(model).mean_speed, 4)


def test_no_step_in_a_steady_trace_is_reported_as_none(stepped, steady):
    """A trace without a step: the score stays below its level, the constant fit is returned with a warning."""
    model, load, _, _ = stepped
    result = identify_cycles(model, steady, tooth_error_deg=0.0, load_model="step")
    assert result.converged and result.load_step is None
    assert any("no load step" in w for w in result.warnings)
    lo, hi = result.load_torque_ci95
    assert lo < load < hi


def test_a_given_step_start_is_fitted_without_its_test(stepped, step_fit, steady):
    """``load_step_start``: from the true time and torque the fit ends at the step its score finds
    (the same optimum, to Brent's 0.01 cycle); on the steady trace the step is fitted anyway, its
    change's interval holding 0 and the load torque's the truth."""
    model, load, (t_step, after), trace = stepped
    given = identify_cycles(model, trace, tooth_error_deg=0.0, load_model="step", load_step_start=(t_step, after),
                            profile=False)
    cycle_s = CYCLE / np.mean(trace.speed_rad_s)
    assert given.converged
    assert given.load_step["time_s"]["value"] == pytest.approx(step_fit.load_step["time_s"]["value"], abs=0.02 * cycle_s)
    found = step_fit.load_step["torque"]
    assert abs(given.load_step["torque"]["value"] - found["value"]) < 0.05 * (found["ci95"][1] - found["ci95"][0])
    forced = identify_cycles(model, steady, tooth_error_deg=0.0, load_model="step", profile=False,
                             load_step_start=(steady.time_s[0] + 0.5 * (steady.time_s[-1] - steady.time_s[0]), 1.2 * load))
    assert forced.converged and not any("no load step" in w for w in forced.warnings)
    lo, hi = forced.load_step["change"]["ci95"]
    assert lo < 0 < hi
    lo, hi = forced.load_torque_ci95
    assert lo < load < hi


@pytest.mark.parametrize("start, load_model, message", [
    ((0.05, 5.0), "constant", "load_step_start: needs load_model 'step', got 'constant'"),
    ((9.0, 5.0), "step", r"load_step_start: time 9 s lies outside the trace"),
    ((float("nan"), 5.0), "step", "load_step_start: expected finite"),
    ((0.05,), "step", r"load_step_start: expected \(time_s, torque\)"),
])
def test_bad_load_step_start(stepped, start, load_model, message):
    model, _, _, trace = stepped
    with pytest.raises(enginedyn.InputError, match=message):
        identify_cycles(model, trace, load_model=load_model, load_step_start=start)


def test_bad_load_model(stepped):
    model, _, _, trace = stepped
    with pytest.raises(enginedyn.InputError, match="load_model: expected one of constant, step, got 'ramp'"):
        identify_cycles(model, trace, load_model="ramp")


def test_a_directory_of_traces_is_fitted_with_a_load_step_each(stepped, step_fit, tmp_path, monkeypatch):
    """``identify DIRECTORY --per-cycle --load-model step``: every trace's JSON is the step fit of that
    trace alone, the summary has the step's time and torque; a resumed batch with the constant
    load model fits the trace again (its result is of another kind)."""
    from enginedyn import batch

    _, _, _, trace = stepped
    traces = tmp_path / "traces"
    traces.mkdir()
    trace.save(traces / "a.csv")
    code, out, err = run_main(["identify", str(BENCH), str(traces), "--per-cycle", "--load-model", "step",
                               "--tooth-error-deg", "0", "--no-progress"])
    assert code == 0, err
    alone = json.loads((traces / "identified" / "a.json").read_text())
    assert alone["load_model"] == "step"
    for key in ("time_s", "torque", "change"):  # the CSV rounds the trace
        assert alone["load_step"][key]["value"] == pytest.approx(step_fit.load_step[key]["value"], rel=1e-5)
        assert alone["load_step"][key]["ci95"] == pytest.approx(step_fit.load_step[key]["ci95"], rel=1e-4)
    report = json.loads(out)
    assert report["fitted"] == 1 and report["failed"] == 0
    row = pd.read_csv(report["summary"]).iloc[0]
    assert row["load_step_time_s"] == pytest.approx(step_fit.load_step["time_s"]["value"], rel=1e-5)
    assert row["load_step_torque"] == pytest.approx(step_fit.load_step["torque"]["value"], rel=1e-5)
    calls = []
    monkeypatch.setattr(batch, "_fit_one", lambda *args: calls.append(args) or {"status": "ok"})
    again = batch.identify_batch(stepped[0].config, traces, per_cycle=True, resume=True, progress=False)
    assert again.fitted == 1 and len(calls) == 1
    with pytest.raises(enginedyn.InputError, match="a load step needs per_cycle"):
        batch.identify_batch(stepped[0].config, traces, load_model="step", progress=False)
