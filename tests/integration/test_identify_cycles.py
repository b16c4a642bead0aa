"""identify --per-cycle: the transient fit against simulated transients (CVODES, segments chained cycle by cycle)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import enginedyn
from enginedyn.errors import InputError
from enginedyn.results import CycleEstimate
from enginedyn.solvers.transient_fit import identify_cycles
from tests.cli_helpers import one_line, run_cli
from tests.configs import CONFIGS
from tests.transient_traces import edge_trace, transient_history

IDLE = CONFIGS / "four_cylinder_rigid_idle.yaml"
START_DEG, END_DEG = 100.0, 7 * 720.0 + 300.0  # cycles 0 and 7 incomplete, 1..6 complete
MISFIRE = (3, 3)  # (cycle, cylinder): a complete misfire
NOISE = 1e-3


def _truth(cycles: int, cylinders: int, misfire) -> np.ndarray:
    levels = np.zeros((cycles, cylinders))
    for c, j in misfire:
        levels[c, j - 1] = 1.0
    return levels


@pytest.fixture(scope="module")
def idle():
    model = enginedyn.build_model(enginedyn.load_config(IDLE))
    truth = _truth(8, 4, [MISFIRE])
    history = transient_history(model, truth, start_deg=START_DEG, end_deg=END_DEG, speed=170.0)
    return model, truth, edge_trace(history), edge_trace(history, noise_rel=NOISE, seed=5)


@pytest.fixture(scope="module")
def noisy_fit(idle):
    model, _, _, noisy = idle
    return identify_cycles(model, noisy, tooth_error_deg=0.0)


def test_misfire_found_and_levels_within_their_intervals(idle, noisy_fit):
    _, truth, _, noisy = idle
    result = noisy_fit
    assert result.converged
    assert [c["index"] for c in result.cycles] == [1, 2, 3, 4, 5, 6]
    assert result.misfires() == [MISFIRE]
    m = result.levels()
    ci = np.array([c["misfire_ci95"] for c in result.cycles])
    inside = (ci[:, :, 0] <= truth[1:7]) & (truth[1:7] <= ci[:, :, 1])
    assert inside.mean() >= 0.9
    z = np.abs(m - truth[1:7]) / ((ci[:, :, 1] - ci[:, :, 0]) / (2 * 1.959964))
    assert z.max() < 4.0
    # the noise level from the residuals: the relative noise of the trace times its speed
    assert result.noise_std == pytest.approx(NOISE * np.mean(noisy.speed_rad_s), rel=0.1)
    lo, hi = result.load_torque_ci95
    assert lo < 6.0 < hi
    imep = np.array([c["imep_pa"] for c in result.cycles])
    assert np.allclose(imep, 1e5 * (1 - m))


def test_noise_free_levels_exact(idle):
    """Against the CVODES truth: every level and the load torque to ~1e-6."""
    model, truth, clean, _ = idle
    result = identify_cycles(model, clean, tooth_error_deg=0.0, noise_std=0.17)
    assert np.max(np.abs(result.levels() - truth[1:7])) < 1e-6
    assert result.load_torque == pytest.approx(6.0, abs=1e-5)
    # the cycle starts on the trace's clock: the time of the edge at 720 c deg
    for cycle in result.cycles:
        row = np.flatnonzero(np.isclose(clean.crank_angle_deg, 720.0 * cycle["index"]))[0]
        assert cycle["start_time_s"] == pytest.approx(clean.time_s[row], abs=1e-9)


def test_fit_flywheel_inertia(idle):
    """The config's flywheel 20 % light: --fit recovers the truth (0.10 kg m^2) within its interval,
    a profile-likelihood interval: the fits with the inertia set (``parameters=``) at either end
    lie the chi^2(1) 95 % level (3.84) above the best fit (no tooth errors, the noise level given:
    chi^2 = rows x RMS^2 / sigma^2, the levels' priors negligible)."""
    model, truth, _, noisy = idle
    light = enginedyn.build_model(enginedyn.load_config(IDLE, {"load.flywheel_inertia": 0.08}))
    sigma = NOISE * float(np.mean(noisy.speed_rad_s))
    result = identify_cycles(light, noisy, tooth_error_deg=0.0, fit=["load.flywheel_inertia"], noise_std=sigma)
    fitted = result.fitted["load.flywheel_inertia"]
    lo, hi = fitted["ci95"]
    assert lo < 0.10 < hi and hi - lo < 0.02
    assert result.misfires() == [MISFIRE]
    rows = noisy.speed_rad_s.size - 1
    for end in (lo, hi):
        held = identify_cycles(light, noisy, tooth_error_deg=0.0, parameters={"load.flywheel_inertia": end}, noise_std=sigma)
        assert rows * (held.residual_rms ** 2 - result.residual_rms ** 2) / sigma ** 2 == pytest.approx(3.84, abs=0.15)


def test_save_load_roundtrip(noisy_fit, tmp_path):
    path = noisy_fit.save(tmp_path / "cycles.json")
    again = CycleEstimate.load(path)
    assert again.cycles == noisy_fit.cycles and again.fitted == noisy_fit.fitted
    assert np.array_equal(again.fit_predicted, noisy_fit.fit_predicted)
    table = noisy_fit.to_pandas()
    assert len(table) == 24 and table["misfired"].sum() == 1


def test_bad_fit_keys(idle):
    model, _, clean, _ = idle
    with pytest.raises(InputError, match="load.flywheel_inertia: the start -0.1 lies outside"):
        identify_cycles(model, clean, fit=["load.flywheel_inertia"], parameters={"load.flywheel_inertia": -0.1})
    with pytest.raises(InputError, match="engine.firing_order: not a numeric"):
        identify_cycles(model, clean, fit=["engine.firing_order"])
    with pytest.raises(InputError, match="load.nope: not a numeric parameter"):
        identify_cycles(model, clean, fit=["load.nope"])
    with pytest.raises(InputError, match="carries the constant load torque"):
        identify_cycles(model, clean, fit=["load.resisting_torque.constant"])


def test_single_cylinder_flexible_short_trace():
    """The paper's 2-DOF single-cylinder engine (flexible output shaft), one complete cycle misfiring."""
    model = enginedyn.build_model(enginedyn.load_config(CONFIGS / "single_cylinder_2dof.yaml"))
    truth = np.array([[0.1], [1.0], [0.1]])
    trace = edge_trace(transient_history(model, truth, start_deg=500.0, end_deg=2 * 720.0 + 200.0, speed=305.0))
    result = identify_cycles(model, trace, tooth_error_deg=0.0, noise_std=0.3)
    assert [c["index"] for c in result.cycles] == [1]
    assert result.levels()[0, 0] == pytest.approx(1.0, abs=1e-5)
    assert result.misfires() == [(1, 1)]
    assert result.load_torque == pytest.approx(2.0, abs=1e-4)


def test_cli_per_cycle(idle, tmp_path):
    _, _, _, noisy = idle
    trace = noisy.save(tmp_path / "trace.csv")
    out = tmp_path / "cycles.json"
    proc = run_cli(["identify", str(IDLE), str(trace), "--per-cycle", "--tooth-error-deg", "0",
                    "--fit", "load.flywheel_inertia", "--fit", "operating_point.mean_effective_pressure",
                    "--json", str(out), "--plot", str(tmp_path / "cycles.png")])
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    for key in ("cycles", "fitted", "load_torque", "residual_rms", "noise_std", "converged", "warnings"):
        assert key in data
    cycle = data["cycles"][2]
    for key in ("index", "start_time_s", "imep_pa", "imep_ci95", "misfire", "misfire_ci95", "misfired"):
        assert key in cycle
    assert cycle["misfired"] == [False, False, True, False]
    # p_eff only scales the levels, which are all free: undetermined, reported as null with a warning
    assert data["fitted"]["operating_point.mean_effective_pressure"] == {"value": None, "ci95": None}
    assert any("operating_point.mean_effective_pressure" in w for w in data["warnings"])
    lo, hi = data["fitted"]["load.flywheel_inertia"]["ci95"]
    assert lo < 0.10 < hi
    assert (tmp_path / "cycles.png").stat().st_size > 0


def test_cli_bad_input(idle, tmp_path):
    _, _, _, noisy = idle
    trace = noisy.save(tmp_path / "trace.csv")
    for fit, text in (("engine.firing_order", "--fit: engine.firing_order: not a numeric"),
                      ("load.nope", "--fit: load.nope: not a numeric parameter")):
        proc = run_cli(["identify", str(IDLE), str(trace), "--per-cycle", "--fit", fit])
        assert proc.returncode == 2
        one_line(proc.stderr, text)
    proc = run_cli(["identify", str(IDLE), str(trace), "--load-model", "step"])
    assert proc.returncode == 2
    one_line(proc.stderr, "--load-model: the steady fit has one load torque; a load step needs --per-cycle")
    short = tmp_path / "short.csv"
    keep = noisy.crank_angle_deg <= 1400.0  # from 102 deg: no complete cycle
    enginedyn.io.traces.write_trace(short, {k: v[keep] for k, v in noisy.columns().items()})
    proc = run_cli(["identify", str(IDLE), str(short), "--per-cycle"])
    assert proc.returncode == 2
    one_line(proc.stderr, "no complete cycle")
    out = tmp_path / "partial.json"
    proc = run_cli(["identify", str(IDLE), str(trace), "--per-cycle", "--tooth-error-deg", "0", "--set",
                    "solver.max_iterations=1", "--json", str(out)])
    assert proc.returncode == 3
    assert json.loads(out.read_text())["converged"] is False


def test_a_directory_of_traces_is_fitted_cycle_by_cycle(idle, noisy_fit, tmp_path, monkeypatch):
    """``identify DIRECTORY --per-cycle``: every trace's JSON is the per-cycle result of that trace
    alone, the summary lists the misfires as cycle:cylinder, a resumed batch fits nothing again
    and a steady batch over the same output fits every trace again."""
    from enginedyn import batch

    _, _, _, noisy = idle
    traces = tmp_path / "traces"
    traces.mkdir()
    noisy.save(traces / "a.csv")
    noisy.save(traces / "b.csv")
    config = enginedyn.load_config(IDLE)
    report = batch.identify_batch(config, traces, per_cycle=True, tooth_error_deg=0.0, progress=False)
    table = report.to_pandas().set_index("trace")
    assert (report.total, report.fitted, report.failed, report.bad_input) == (2, 2, 0, 0), table.to_dict("records")
    assert list(table["misfires"]) == ["3:3", "3:3"] and list(table["cycles"]) == [6, 6]
    alone = json.loads((traces / "identified" / "a.json").read_text())
    assert np.array([c["misfire"] for c in alone["cycles"]]) == pytest.approx(noisy_fit.levels(), abs=1e-6)  # the CSV rounds the trace
    calls = []
    monkeypatch.setattr(batch, "_fit_one", lambda *args: calls.append(args) or {"status": "ok"})
    again = batch.identify_batch(config, traces, per_cycle=True, resume=True, progress=False)
    assert (again.skipped, again.fitted, calls) == (2, 0, [])
    steady = batch.identify_batch(config, traces, resume=True, progress=False)
    assert steady.fitted == 2 and len(calls) == 2


def test_cli_directory_takes_per_cycle_and_checks_fit_keys_first(idle, tmp_path):
    """``identify DIRECTORY --per-cycle --fit KEY`` reaches the batch, which refuses a bad key in
    one line before any trace is fitted."""
    _, _, _, noisy = idle
    (tmp_path / "traces").mkdir()
    noisy.save(tmp_path / "traces" / "a.csv")
    proc = run_cli(["identify", str(IDLE), str(tmp_path / "traces"), "--per-cycle", "--fit", "load.nope", "--no-progress"])
    assert proc.returncode == 2
    one_line(proc.stderr, "--fit: load.nope: not a numeric parameter")
    assert not (tmp_path / "traces" / "identified" / "a.json").exists()


def test_a_cut_to_the_end_of_the_trace(idle):
    """An ignition cut from cycle 2 that lasts to the trace's end 200 deg past a cycle start, where
    the trace covers the last firing's stroke for 20 deg only: noise free, the cut found and every
    level within 2e-4 (the prior of standard deviation 10 of that barely covered firing, about the
    config's healthy level, pulls the levels of the complete cycles by 5e-5; one of 1 pulls them by
    3.5e-3, the level held at the config's by 1e-2)."""
    model = idle[0]
    truth = _truth(4, 4, [(c, j) for c in (2, 3) for j in range(1, 5)])
    trace = edge_trace(transient_history(model, truth, start_deg=START_DEG, end_deg=3 * 720.0 + 200.0, speed=170.0))
    result = identify_cycles(model, trace, tooth_error_deg=0.0, noise_std=0.17)
    assert [c["index"] for c in result.cycles] == [1, 2]
    assert np.max(np.abs(result.levels() - truth[1:3])) < 2e-4
    assert result.misfires() == [(2, j) for j in range(1, 5)]


def test_same_fit_in_processes_of_other_hash_seeds(idle, tmp_path):
    """One trace with tooth errors fitted in two processes of different PYTHONHASHSEED (and so
    memory layouts, which move the rounding in IPOPT's linear algebra and its path): the same
    levels and load torque to 1e-9."""
    _, _, _, noisy = idle
    keep = noisy.crank_angle_deg <= 3 * 720.0 + 400.0  # cycles 1 and 2 complete, the end 400 deg into cycle 3
    trace = tmp_path / "trace.csv"
    enginedyn.io.traces.write_trace(trace, {k: v[keep] for k, v in noisy.columns().items()})
    fits = []
    for seed in ("0", "1"):
        out = tmp_path / f"fit{seed}.json"
        proc = subprocess.run([sys.executable, "-m", "enginedyn", "identify", str(IDLE), str(trace), "--per-cycle",
                               "--tooth-error-deg", "0.05", "--json", str(out)], capture_output=True, text=True,
                              timeout=300, env={**os.environ, "PYTHONHASHSEED": seed})
        assert proc.returncode == 0, proc.stderr
        fits.append(json.loads(out.read_text()))
    levels = [np.array([c["misfire"] for c in fit["cycles"]]) for fit in fits]
    assert levels[0].shape == (2, 4)
    assert np.max(np.abs(levels[0] - levels[1])) < 1e-9
    assert fits[0]["load_torque"] == pytest.approx(fits[1]["load_torque"], abs=1e-9)


def test_too_long_a_trace_is_refused_in_one_line(idle, monkeypatch):
    from enginedyn.solvers import transient_fit

    model, _, _, noisy = idle
    monkeypatch.setattr(transient_fit, "MAX_INTERVALS", 500)
    with pytest.raises(InputError, match=r"6 cycles make \d+ mesh intervals, more than the 500"):
        identify_cycles(model, noisy)
