"""Truncated and foreign files give one clear line (a resumed sweep starts afresh with a warning),
outputs are replaced atomically, and a batch's output directory is locked (docs/reliability.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from enginedyn import load_config
from enginedyn.errors import InputError
from enginedyn.io.files import LOCK_NAME, BatchLockWarning, atomic_path, atomic_write, batch_lock
from enginedyn.io.traces import read_trace, write_trace
from enginedyn.results import PeriodicOrbit, SimulationResult
from enginedyn.scale.engine_map import EngineMap, engine_map
from tests.cli_helpers import one_line, run_main

RIGID = "four_cylinder_rigid.yaml"
P_EFF = "operating_point.mean_effective_pressure"
SWEEP = ["sweep", RIGID, "--param", P_EFF, "--start", "6 bar", "--stop", "6.4 bar", "--max-points", "4", "--no-progress"]


def _truncate(path, fraction: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """A finished short sweep and its checkpoint (JSON + state NPZ)."""
    out = tmp_path_factory.mktemp("sweep")
    code, stdout, err = run_main([*SWEEP, "--json", str(out / "branch.json")])
    assert code == 0, err
    return out, json.loads(stdout)["n_points"]


@pytest.mark.parametrize("damaged", ["branch.json", "branch.state.npz"])
def test_resume_from_a_truncated_checkpoint_starts_afresh(sweep_dir, damaged, tmp_path):
    source, n_points = sweep_dir
    for name in ("branch.json", "branch.state.npz"):
        (tmp_path / name).write_bytes((source / name).read_bytes())
    _truncate(tmp_path / damaged)
    code, stdout, err = run_main([*SWEEP, "--json", str(tmp_path / "branch.json"), "--resume"])
    line = one_line(err, "warning", "--resume", damaged, "starts afresh")
    assert code == 0, line
    assert json.loads(stdout)["n_points"] == n_points  # the whole sweep again
    again = json.loads((tmp_path / "branch.json").read_text())
    assert [p["value"] for p in again["points"]] == [p["value"] for p in json.loads((source / "branch.json").read_text())["points"]]


def test_resume_from_the_checkpoint_of_another_engine_is_refused(sweep_dir, tmp_path):
    source, _ = sweep_dir
    for name in ("branch.json", "branch.state.npz"):
        (tmp_path / name).write_bytes((source / name).read_bytes())
    before = (tmp_path / "branch.json").read_bytes()
    code, _, err = run_main([*SWEEP, "--json", str(tmp_path / "branch.json"), "--resume", "--set", "engine.bore=0.081"])
    line = one_line(err, "another engine", "engine.bore = 0.08 there, 0.081 here")
    assert code == 2, line
    assert (tmp_path / "branch.json").read_bytes() == before  # left as it was


def test_resume_from_a_foreign_file_starts_afresh(tmp_path):
    (tmp_path / "branch.json").write_text('{"mean_speed": 3}\n')  # a JSON, not a branch
    code, _, err = run_main([*SWEEP, "--max-points", "2", "--json", str(tmp_path / "branch.json"), "--resume"])
    one_line(err, "not a readable Branch result", "KeyError")
    assert code == 0


@pytest.fixture(scope="module")
def steady_json(tmp_path_factory):
    out = tmp_path_factory.mktemp("steady") / "steady.json"
    code, _, err = run_main(["steady", RIGID, "--json", str(out)])
    assert code == 0, err
    return out


@pytest.mark.parametrize("damaged", [".json", ".npz"])
def test_truncated_result_is_one_line(steady_json, damaged, tmp_path):
    data = json.loads(steady_json.read_text())
    data["waveforms"]["npz"] = str(tmp_path / "steady.npz")  # the copy, not the file it was saved beside
    (tmp_path / "steady.json").write_text(json.dumps(data))
    (tmp_path / "steady.npz").write_bytes(steady_json.with_suffix(".npz").read_bytes())
    assert PeriodicOrbit.load(tmp_path / "steady.json").mean_speed == data["mean_speed"]
    _truncate(tmp_path / f"steady{damaged}")
    with pytest.raises(InputError, match=f"steady{damaged}.*not a readable|steady.json: not a readable"):
        PeriodicOrbit.load(tmp_path / "steady.json")
    code, _, err = run_main(["steady", RIGID, "--from", str(tmp_path / "steady.json")])
    one_line(err, "--from", "not a readable PeriodicOrbit result")
    assert code == 2


def test_truncated_simulation_and_map_are_one_line(tmp_path):
    code, _, err = run_main(["simulate", RIGID, "--duration", "0.02", "--initial-speed", "200", "--out", str(tmp_path / "sim"),
                             "--no-progress"])
    assert code == 0, err
    assert SimulationResult.load(tmp_path / "sim").t.size > 10
    _truncate(tmp_path / "sim" / "histories.npz")
    with pytest.raises(InputError, match="histories.npz|summary.json"):
        SimulationResult.load(tmp_path / "sim")
    result = engine_map(load_config(RIGID), [f"{P_EFF}=6 bar:7 bar:2"], out=tmp_path / "map.parquet", scheduler="none",
                        progress=False)
    assert len(EngineMap.load(tmp_path / "map.parquet").table) == len(result.table)
    _truncate(tmp_path / "map.parquet")
    with pytest.raises(InputError, match="map.parquet: not a readable engine map"):
        EngineMap.load(tmp_path / "map.parquet")


def test_truncated_mdf_trace_is_one_line(tmp_path):
    angle = 6.0 * np.arange(241)
    speed = np.full(angle.size, 200.0)
    path = write_trace(tmp_path / "trace.mf4", {"crank_angle_deg": angle, "speed_rad_s": speed,
                                                "time_s": np.radians(angle) / 200.0})
    assert read_trace(path).cycles == pytest.approx(2.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace.mf4"]  # no temporary file left
    _truncate(path, 0.3)
    code, _, err = run_main(["identify", RIGID, str(path)])
    one_line(err, "trace.mf4")
    assert code == 2


# ---------------------------------------------------------------------------------------------
# Atomic replace


def test_failed_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old\n")

    def fail(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, fail)
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "out.mf4") as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("disk full")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_concurrent_writers_never_interleave(tmp_path):
    """Two writers replace one file 20 times each with 400 kB of their own byte while a reader reads
    it: every read is wholly one writer's content."""
    target = tmp_path / "out.bin"
    size = 400_000
    atomic_write(target, lambda fh: fh.write(b"a" * size))
    stop = threading.Event()
    seen: list[set] = []

    def writer(byte: bytes):
        for _ in range(20):
            atomic_write(target, lambda fh: [fh.write(byte * (size // 8)) for _ in range(8)])

    def reader():
        while not stop.is_set():
            data = target.read_bytes()
            seen.append((len(data), frozenset(data)))

    threads = [threading.Thread(target=writer, args=(b,)) for b in (b"a", b"b")]
    watcher = threading.Thread(target=reader)
    watcher.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stop.set()
    watcher.join()
    assert len(seen) > 5
    assert all(n == size and len(chars) == 1 for n, chars in seen)


# ---------------------------------------------------------------------------------------------
# The lock of a batch's output directory


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_batch_lock(tmp_path):
    with batch_lock(tmp_path) as lock:
        assert json.loads(lock.read_text())["pid"] == os.getpid()
        with pytest.raises(InputError, match=f"another batch \\(pid {os.getpid()}\\) is writing here"):
            with batch_lock(tmp_path):
                pass
    assert not (tmp_path / LOCK_NAME).exists()
    dead = _dead_pid()
    (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": dead, "host": os.uname().nodename}))
    with pytest.warns(BatchLockWarning, match=f"pid {dead}"), batch_lock(tmp_path) as lock:
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK_NAME).exists()


def test_second_batch_is_refused(tmp_path):
    """identify over a directory and map, while a running process holds their output's lock."""
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        traces, out = tmp_path / "traces", tmp_path / "traces" / "identified"
        out.mkdir(parents=True)
        (traces / "a.csv").write_text("crank_angle_deg,speed_rad_s\n0,200\n")
        (out / LOCK_NAME).write_text(json.dumps({"pid": holder.pid, "host": os.uname().nodename}))
        code, _, err = run_main(["identify", RIGID, str(traces), "--no-progress"])
        one_line(err, f"another batch (pid {holder.pid})", str(out))
        assert code == 2
        parts = tmp_path / "map.parquet.parts"
        parts.mkdir()
        (parts / LOCK_NAME).write_text(json.dumps({"pid": holder.pid, "host": os.uname().nodename}))
        code, _, err = run_main(["map", RIGID, "--grid", f"{P_EFF}=6 bar:7 bar:2", "--out", str(tmp_path / "map.parquet"),
                                 "--scheduler", "none", "--no-progress"])
        one_line(err, f"another batch (pid {holder.pid})")
        assert code == 2
        assert json.loads((parts / LOCK_NAME).read_text())["pid"] == holder.pid  # the holder's lock is left alone
    finally:
        holder.kill()
        holder.wait()
    with pytest.warns(BatchLockWarning, match=f"pid {holder.pid}"):  # the ended holder's lock is taken over
        result = engine_map(load_config(RIGID), [f"{P_EFF}=6 bar:7 bar:2"], out=tmp_path / "map.parquet",
                            scheduler="none", progress=False)
    assert len(result.table) == 2 and not (parts / LOCK_NAME).exists()
