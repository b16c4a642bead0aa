"""Engine maps (`enginedyn map`, `enginedyn.scale.engine_map`): serial and Dask backends agree point
by point, a killed worker loses no point, a resumed map recomputes nothing, failing points are
recorded with their message, coexisting states at a fold get one row each."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import threading
import time

import numpy as np
import pandas as pd
import pytest

from enginedyn import build_model, energy_balance_speed, load_config, steady_state
from enginedyn.cli import main
from enginedyn.scale import engine_map as engine_map_module
from enginedyn.scale.engine_map import EngineMap, engine_map, parts_directory
from enginedyn.solvers import selfcheck
from tests.cli_helpers import one_line

P_EFF = "operating_point.mean_effective_pressure"
GEAR = "load.vehicle.gear_ratio"
GRID = [f"{GEAR}=1.0:2.0:4", f"{P_EFF}=2 bar:8 bar:5"]  # 4 rows of 5 points
FAST = {"solver.intervals": 32}


@pytest.fixture(scope="module")
def rigid():
    return load_config("four_cylinder_rigid.yaml", FAST)


@pytest.fixture(scope="module")
def serial(rigid, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "map.parquet"
    return engine_map(rigid, GRID, out=out, scheduler="none", progress=False), out


def _values(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=["solve_time_s", "message"]).reset_index(drop=True)


def test_the_serial_map_is_a_tidy_table_of_independent_steady_states(rigid, serial):
    result, out = serial
    table = result.table
    assert list(table.columns[:4]) == ["point", "row", GEAR, P_EFF]
    assert len(table) == 20 and (table["status"] == "ok").all() and (table["states"] == 1).all()
    assert sorted(set(table[GEAR])) == pytest.approx([1.0, 4 / 3, 5 / 3, 2.0])
    assert sorted(set(table[P_EFF])) == pytest.approx([2e5, 3.5e5, 5e5, 6.5e5, 8e5])
    # the mean speed rises with p_eff and with the ratio (a road load reduced to the crank by it)
    grid = table.pivot(index=GEAR, columns=P_EFF, values="mean_speed").to_numpy()
    assert np.all(np.diff(grid, axis=1) > 0) and np.all(np.diff(grid, axis=0) > 0)
    for k in (0, 7, 19):  # warm-started along the row = a cold solve of the point alone
        row = table.iloc[k]
        orbit = steady_state(rigid, parameters={GEAR: row[GEAR], P_EFF: row[P_EFF]})
        assert row["mean_speed"] == pytest.approx(orbit.mean_speed, rel=1e-9)
        assert row["cyclic_irregularity"] == pytest.approx(orbit.cyclic_irregularity, rel=1e-6)
        margin = 1 - np.max(np.abs(orbit.floquet_multipliers))
        assert row["floquet_margin"] == pytest.approx(margin, rel=1e-5, abs=1e-9)
        assert bool(row["stable"]) == orbit.stable
    loaded = EngineMap.load(out)
    pd.testing.assert_frame_equal(loaded.table, table)
    assert loaded.axes == result.axes and json.loads(out.with_suffix(".json").read_text())["ok"] == 20


def test_rigid_warm_starts_follow_the_energy_balance(rigid):
    """The rigid engine's mean speed is the energy-balance speed of Eq. 19 to 1e-6, so a warm start
    from the state at 2 bar moved to the balance speed of the new point lies within 1e-3 of the
    speed there (the state itself is 49-76 % off) and Newton's method needs fewer steps from it."""
    model = build_model(rigid)
    start = steady_state(model, parameters={P_EFF: 2e5})
    balance = engine_map_module._balance_speed(model, {P_EFF: 2e5})
    assert start.mean_speed == pytest.approx(energy_balance_speed(model, parameters={P_EFF: 2e5}), rel=1e-6)
    for p_eff in (3.5e5, 8e5):
        guess = engine_map_module._guess([(start, balance)], None, engine_map_module._balance_speed(model, {P_EFF: p_eff}))
        moved = engine_map_module._warm_solve(model, {P_EFF: p_eff}, guess)
        plain = engine_map_module._warm_solve(model, {P_EFF: p_eff}, start)
        assert moved.mean_speed == pytest.approx(plain.mean_speed, rel=1e-9)
        assert np.max(np.abs(guess.node_values - moved.node_values)) <= 1e-3 * moved.mean_speed
        assert np.max(np.abs(start.node_values - moved.node_values)) >= 0.4 * moved.mean_speed
        assert moved.iterations < plain.iterations


def test_a_local_cluster_of_two_workers_gives_the_serial_map(rigid, serial, tmp_path, capsys):
    out = tmp_path / "map.parquet"
    result = engine_map(rigid, GRID, out=out, scheduler="local", jobs=2, progress=False)
    assert "Dask LocalCluster of 2 worker(s); dashboard http" in capsys.readouterr().err
    pd.testing.assert_frame_equal(_values(result.table), _values(serial[0].table), rtol=1e-12)
    assert sorted(p.name for p in parts_directory(out).glob("row_*.json")) == [f"row_{r:04d}.json" for r in range(4)]


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"})
    yield cluster
    cluster.close()


def test_a_killed_worker_loses_no_point(rigid, serial, cluster, tmp_path):
    from distributed import Client

    grid = [f"{GEAR}=1.0:2.0:6", f"{P_EFF}=2 bar:8 bar:5"]  # 6 rows
    reference = engine_map(rigid, grid, scheduler="none", progress=False)
    done: dict = {}
    run = threading.Thread(target=lambda: done.update(result=engine_map(
        rigid, grid, out=tmp_path / "map.parquet", scheduler=cluster.scheduler_address, progress=False)))
    with Client(cluster) as client:
        run.start()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            busy = [worker for worker, tasks in client.processing().items() if tasks]
            if busy:
                break
            time.sleep(0.02)
        assert busy, "no task started"
        time.sleep(0.3)  # in the middle of a row
        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)
        run.join(120)
        assert pid not in client.run(os.getpid).values()  # the nanny started a new worker
    result = done["result"]
    assert len(result.table) == 30 and (result.table["status"] == "ok").all()
    pd.testing.assert_frame_equal(_values(result.table), _values(reference.table), rtol=1e-12)


def test_resume_after_an_interrupt_recomputes_nothing(rigid, serial, tmp_path, monkeypatch):
    out = tmp_path / "map.parquet"
    calls = []
    original = engine_map_module.run_chunk

    def interrupted(payload):
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C during the third row
        calls.append(payload["name"])
        return original(payload)

    monkeypatch.setattr(engine_map_module, "run_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        engine_map(rigid, GRID, out=out, scheduler="none", progress=False)
    parts = parts_directory(out)
    assert sorted(p.name for p in parts.glob("row_*.json")) == ["row_0000.json", "row_0001.json"] and not out.exists()
    stamps = {p.name: p.stat().st_mtime_ns for p in parts.glob("row_*.json")}
    calls.clear()
    monkeypatch.setattr(engine_map_module, "run_chunk", lambda payload: calls.append(payload["name"]) or original(payload))
    result = engine_map(rigid, GRID, out=out, scheduler="none", progress=False, resume=True)
    assert calls == ["row_0002", "row_0003"] and result.kept == 10
    assert {p.name: p.stat().st_mtime_ns for p in parts.glob("row_*.json") if p.name in stamps} == stamps
    pd.testing.assert_frame_equal(_values(result.table), _values(serial[0].table), rtol=1e-12)
    calls.clear()
    again = engine_map(rigid, GRID, out=out, scheduler="none", progress=False, resume=True)
    assert calls == [] and again.kept == 20 and again.summary()["points_per_s"] is None
    with pytest.raises(Exception, match="resume: .* another map"):
        engine_map(rigid, [GRID[0], f"{P_EFF}=2 bar:8 bar:3"], out=out, scheduler="none", progress=False, resume=True)


def test_a_failing_point_is_recorded_with_its_message(tmp_path, capsys):
    """At 0.2 bar the rigid engine cannot drive the vehicle: no steady state. The map goes on,
    records the point with the energy balance's message and exits 3 with the table written."""
    out = tmp_path / "map.csv"
    code = main(["map", "four_cylinder_rigid.yaml", "--set", "solver.intervals=32", "--grid", f"{P_EFF}=0.2 bar:6.2 bar:3",
                 "--out", str(out), "--scheduler", "none", "--no-progress", "--outputs", "mean_speed,stable"])
    captured = capsys.readouterr()
    assert code == 3 and "1 point(s) failed" in captured.err
    table = pd.read_csv(out)
    assert list(table["status"]) == ["failed", "ok", "ok"]
    assert "no rotating steady state" in table["message"][0] and "p_eff >" in table["message"][0]
    assert math.isnan(table["mean_speed"][0]) and table["mean_speed"][1] > 0
    assert json.loads(captured.out)["failed_points"] == 1


@pytest.mark.parametrize("argv, expect", [
    (["--grid", f"{P_EFF}=2 bar:8 bar"], ["--grid", "KEY=START:STOP:N"]),
    (["--grid", "engine.no_such_key=1:2:3"], ["--grid", "not a numeric parameter"]),
    (["--grid", f"{P_EFF}=2 bar:8 bar:0"], ["--grid", "at least 1"]),
    (["--grid", f"{P_EFF}=2 bar:8 bar:x"], ["--grid", "integer"]),
    (["--grid", f"{P_EFF}=2 parsecs:8 bar:3"], ["--grid", P_EFF]),
    (["--grid", f"{P_EFF}=2 bar:8 bar:3", "--outputs", "mean_sped"], ["--outputs", "mean_speed"]),
    (["--grid", f"{P_EFF}=2 bar:8 bar:3", "--scheduler", "none", "--jobs", "0"], ["--jobs", "at least 1"]),
    ([], ["--grid or --points"]),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, expect):
    code = main(["map", "four_cylinder_rigid.yaml", "--out", str(tmp_path / "m.parquet"), "--no-progress", *argv])
    assert code == 2
    one_line(capsys.readouterr().err, *expect)


def test_points_file(tmp_path, capsys, rigid):
    points = tmp_path / "points.csv"
    points.write_text(f"{P_EFF},{GEAR}\n4 bar,1.29\n600000,1.5\n")
    out = tmp_path / "m.parquet"
    code = main(["map", "four_cylinder_rigid.yaml", "--set", "solver.intervals=32", "--points", str(points),
                 "--out", str(out), "--scheduler", "none", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    table = pd.read_parquet(out)
    assert list(table[P_EFF]) == [4e5, 6e5]
    orbit = steady_state(rigid, parameters={P_EFF: 6e5, GEAR: 1.5})
    assert table["mean_speed"][1] == pytest.approx(orbit.mean_speed, rel=1e-9)
    (tmp_path / "bad.csv").write_text(f"{P_EFF},engine.nonsense\n4 bar,1\n")
    code = main(["map", "four_cylinder_rigid.yaml", "--points", str(tmp_path / "bad.csv"), "--out", str(out)])
    one_line(capsys.readouterr().err, "--points", "unknown column(s) engine.nonsense")
    assert code == 2


def test_coexisting_states_at_a_fold_get_one_row_each():
    """The soft coupling from 6 bar down: the upper branch folds at 5.14 bar and comes back along
    an unstable branch, so 6, 5.6 and 5.2 bar have two states each, the stable one first; 5 bar,
    below the fold, is not on the branch: its state is the one the steady solve's fallback finds
    there, held at the order-1 resonance (318.7 rad/s), far below the branch."""
    soft = load_config("single_cylinder_soft_coupling.yaml", FAST)
    result = engine_map(soft, {P_EFF: [6e5, 5.6e5, 5.2e5, 5.0e5]}, follow="always", scheduler="none", progress=False)
    table = result.table
    assert list(table["states"]) == [2, 2, 2, 2, 2, 2, 1]
    both = table[table["states"] == 2]
    assert (both["status"] == "ok").all()
    assert list(both["stable"]) == [True, False] * 3
    upper, lower = both[both["state"] == 0], both[both["state"] == 1]
    assert np.all(upper["mean_speed"].to_numpy() > lower["mean_speed"].to_numpy())
    assert lower["mean_speed"].to_numpy() == pytest.approx([667.63, 671.03, 682.59], abs=0.05)
    folds = [sp for sp in result.special_points if sp["type"] == "fold"]
    assert len(folds) == 1 and folds[0]["value"] == pytest.approx(5.1394e5, rel=1e-3)
    assert upper["mean_speed"].iloc[1] == pytest.approx(steady_state(soft, parameters={P_EFF: 5.6e5}).mean_speed, rel=1e-9)
    below = steady_state(soft, parameters={P_EFF: 5.0e5})
    assert below.route.startswith("continuation in p_eff") and below.mean_speed < 400
    assert table["status"].iloc[-1] == "ok"
    assert table["mean_speed"].iloc[-1] == pytest.approx(below.mean_speed, rel=1e-9)


def test_the_heat_map_is_drawn_and_written(serial, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from enginedyn.plotting import plot_map

    result, _ = serial
    path = tmp_path / "map.png"
    fig = plot_map(result, "mean_speed", path=path)
    (ax, colorbar) = fig.axes
    assert ax.get_xlabel() == P_EFF and ax.get_ylabel() == GEAR and colorbar.get_ylabel() == "mean_speed"
    assert path.stat().st_size > 5_000
    with pytest.raises(ValueError, match="output: 'nothing'"):
        plot_map(result, "nothing")


def test_derivative_columns_are_the_slopes_of_the_map(tmp_path, capsys):
    """``d(mean_speed)/d(KEY)`` columns (the adjoint of each steady state) against central
    differences of the map's own neighbouring points, along p_eff and along the gear ratio; a
    derivative of an unknown key or of an output that has none is refused."""
    h_p, h_g = 0.01e5, 0.002
    out = tmp_path / "d.csv"
    code = main(["map", "four_cylinder_rigid.yaml", "--set", "solver.intervals=32", "--no-progress",
                 "--grid", f"{GEAR}={1.29 - h_g}:{1.29 + h_g}:3", "--grid", f"{P_EFF}={5e5 - h_p}:{5e5 + h_p}:3",
                 "--outputs", f"mean_speed,d(mean_speed)/d({P_EFF}),d(mean_speed)/d({GEAR}),misfire_sensitivity",
                 "--scheduler", "none", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(out).sort_values([GEAR, P_EFF]).reset_index(drop=True)
    speed = table["mean_speed"].to_numpy().reshape(3, 3)  # [gear, p_eff]
    middle = table.iloc[4]
    assert middle[f"d(mean_speed)/d({P_EFF})"] == pytest.approx((speed[1, 2] - speed[1, 0]) / (2 * h_p), rel=1e-5)
    assert middle[f"d(mean_speed)/d({GEAR})"] == pytest.approx((speed[2, 1] - speed[0, 1]) / (2 * h_g), rel=1e-5)
    assert middle["misfire_sensitivity"] < 0  # a misfire slows the engine
    for bad, expect in ((f"d(stable)/d({P_EFF})", "stable"), ("d(mean_speed)/d(engine.nonsense)", "engine.nonsense")):
        code = main(["map", "four_cylinder_rigid.yaml", "--grid", f"{P_EFF}=2 bar:3 bar:2", "--outputs", bad,
                     "--out", str(out), "--no-progress"])
        assert code == 2
        one_line(capsys.readouterr().err, "--outputs", expect)


def test_a_point_that_fails_its_self_check_is_a_failed_row(rigid, monkeypatch):
    """The orbit at 6 bar with its energy balance held to zero (and no time for the fallback):
    a failed row with the check's reason; the march, whose states are checked together at the end
    of the row, goes on after it, and the point beyond is the cold solve's state."""
    real = selfcheck.check_stack

    def strict_at_6_bar(model, solver, meshes, values, degree, ps):
        checks = real(model, solver, meshes, values, degree, ps)
        return [dataclasses.replace(check, energy_limit=0.0) if p[model.parameter_index(P_EFF)] == 6e5 else check
                for check, p in zip(checks, ps)]

    monkeypatch.setattr(selfcheck, "check_stack", strict_at_6_bar)
    config = rigid.with_overrides({"solver.fallback_time_limit": 1e-6})
    table = engine_map(config, {P_EFF: [2e5, 4e5, 6e5, 7e5]}, follow="never", scheduler="none", progress=False).table
    assert list(table["status"]) == ["ok", "ok", "failed", "ok"]
    assert table["message"][2].startswith("steady state not confirmed: self-check failed: cycle energy balance misses")
    assert table["mean_speed"][1] > table["mean_speed"][0] > 0 and math.isnan(table["mean_speed"][2])
    assert table["mean_speed"][3] == pytest.approx(steady_state(rigid, parameters={P_EFF: 7e5}).mean_speed, rel=1e-9)
