"""The command line (docs/usage.md): schema, help, argument errors, and a short transient simulation."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from enginedyn.cli import main
from tests.cli_helpers import one_line, run_cli

ROOT = Path(__file__).resolve().parents[2]
RIGID = ROOT / "configs" / "four_cylinder_rigid.yaml"


def _run(argv, cwd=None, console=False):
    return run_cli(argv, cwd=cwd, console=console)


_one_line = one_line


# ---------------------------------------------------------------------------------------------
# schema, help


def test_schema_console_script():
    proc = _run(["schema"], console=True)
    assert proc.returncode == 0, proc.stderr
    schema = json.loads(proc.stdout)
    assert "properties" in schema
    assert {"engine", "load", "operating_point", "model"} <= set(schema["properties"])


def test_schema_in_process(capsys):
    assert main(["schema"]) == 0
    captured = capsys.readouterr()
    schema = json.loads(captured.out)
    assert "engine" in schema["properties"]
    assert captured.err == ""
    # the engine section's keys are described somewhere in the schema
    assert "bore" in json.dumps(schema)


def test_help():
    proc = _run(["--help"])
    assert proc.returncode == 0, proc.stderr
    assert "usage" in proc.stdout.lower()
    for command in ("validate", "schema", "simulate"):
        assert command in proc.stdout


def test_simulate_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--help"])
    assert info.value.code == 0
    assert "--duration" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------
# argument errors: exit 2, one line


def test_unknown_command_subprocess():
    proc = _run(["frobnicate", str(RIGID)])
    assert proc.returncode == 2
    _one_line(proc.stderr, "frobnicate")
    assert proc.stdout == ""


def test_unknown_command_in_process(capsys):
    assert main(["frobnicate"]) == 2
    _one_line(capsys.readouterr().err, "frobnicate")


def test_no_command(capsys):
    assert main([]) == 2
    _one_line(capsys.readouterr().err)


def test_simulate_without_duration_subprocess():
    proc = _run(["simulate", str(RIGID)])
    assert proc.returncode == 2
    _one_line(proc.stderr, "--duration")


def test_simulate_without_duration_in_process(capsys):
    assert main(["simulate", str(RIGID), "--no-progress"]) == 2
    _one_line(capsys.readouterr().err, "--duration")


@pytest.mark.parametrize("duration", ["-1", "0", "-1 s"])
def test_simulate_nonpositive_duration(duration, capsys, tmp_path):
    assert main(["simulate", str(RIGID), f"--duration={duration}", "--no-progress", "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys.readouterr().err, "duration")
    assert not (tmp_path / "o").exists()


def test_simulate_negative_duration_subprocess(tmp_path):
    proc = _run(["simulate", str(RIGID), "--duration", "-1", "--no-progress"], cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc.stderr, "duration")


@pytest.mark.parametrize(
    "args, expect",
    [
        (["--duration", "abc"], "--duration"),
        (["--duration", "0.2 kg"], "--duration"),
        (["--duration", "0.2", "--initial-speed", "fast"], "--initial-speed"),
        (["--duration", "0.2", "--initial-speed", "3000 m"], "--initial-speed"),
        (["--duration", "0.2", "--bogus-option"], "--bogus-option"),
    ],
)
def test_simulate_bad_arguments(args, expect, capsys):
    assert main(["simulate", str(RIGID), "--no-progress", *args]) == 2
    _one_line(capsys.readouterr().err, expect)


def test_simulate_bad_config(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(RIGID.read_text().replace("  bore:", "  bor:"))
    assert main(["simulate", str(path), "--duration", "0.2", "--no-progress"]) == 2
    _one_line(capsys.readouterr().err, "engine.bor", "bore")


def test_simulate_bad_set(capsys):
    assert main(["simulate", str(RIGID), "--duration", "0.2", "--no-progress", "--set", "engine.bore.x=1"]) == 2
    _one_line(capsys.readouterr().err, "engine.bore")


# ---------------------------------------------------------------------------------------------
# a short simulation


@pytest.fixture(scope="module")
def simulation(tmp_path_factory):
    work = tmp_path_factory.mktemp("simulate")
    out_dir = work / "out"
    json_path = work / "result.json"
    proc = _run(
        [
            "simulate",
            str(RIGID),
            "--duration",
            "0.2",
            "--initial-speed",
            "3000 rpm",
            "--out",
            str(out_dir),
            "--json",
            str(json_path),
            "--no-progress",
        ],
        cwd=work,
        console=True,
    )
    return proc, out_dir, json_path


def test_simulate_exit_status(simulation):
    proc, _, _ = simulation
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    json.loads(proc.stdout)  # the summary is printed as JSON


def test_simulate_json(simulation):
    proc, _, json_path = simulation
    assert proc.returncode == 0, proc.stderr
    result = json.loads(json_path.read_text())
    assert {"t", "mean_speed"} <= set(result)
    assert result["t"] == pytest.approx(0.2, rel=1e-6)
    # 3000 rpm = 314.16 rad/s at the start, close to the equilibrium at 8 bar in this gear
    assert result["mean_speed"] == pytest.approx(3000 * 2 * math.pi / 60, rel=0.03)
    assert result == json.loads(proc.stdout) | {"histories": result["histories"]}


def test_simulate_histories_csv(simulation):
    proc, out_dir, json_path = simulation
    assert proc.returncode == 0, proc.stderr
    path = out_dir / "histories.csv"
    assert path.is_file()
    with path.open() as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [list(map(float, row)) for row in reader]
    for column in ("time_s", "crank_angle_deg", "omega", "driving_torque", "resisting_torque"):
        assert column in header
    data = np.array(rows)
    assert data.shape[1] == len(header)
    t = data[:, header.index("time_s")]
    assert t[0] == pytest.approx(0.0)
    assert t[-1] == pytest.approx(0.2, rel=1e-6)
    assert np.all(np.diff(t) > 0)
    omega = data[:, header.index("omega")]
    assert omega[0] == pytest.approx(3000 * 2 * math.pi / 60, rel=1e-9)
    assert np.all(np.isfinite(data))
    # the crank turns: about 0.2 s * 314 rad/s = 63 rad = 3600 deg
    angle = data[:, header.index("crank_angle_deg")]
    assert angle[-1] - angle[0] == pytest.approx(np.degrees(np.sum(0.5 * (omega[1:] + omega[:-1]) * np.diff(t))), rel=1e-3)
    result = json.loads(json_path.read_text())
    assert Path(result["histories"]["csv"]).resolve() == path.resolve()


def test_simulate_histories_npz(simulation):
    proc, out_dir, _ = simulation
    assert proc.returncode == 0, proc.stderr
    path = out_dir / "histories.npz"
    assert path.is_file()
    with np.load(path) as npz:
        assert {"time_s", "crank_angle_deg", "omega", "driving_torque", "resisting_torque"} <= set(npz.files)
        assert npz["time_s"][-1] == pytest.approx(0.2, rel=1e-6)
        assert npz["omega"].shape == npz["time_s"].shape


# ---------------------------------------------------------------------------------------------
# modes

FLEXIBLE = ROOT / "configs" / "four_cylinder_flexible.yaml"


def test_modes_json_and_campbell_plot(tmp_path, capsys):
    out, png = tmp_path / "modes.json", tmp_path / "campbell.png"
    assert main(["modes", str(FLEXIBLE), "--json", str(out), "--plot", str(png), "--max-speed", "6000 rpm"]) == 0
    assert capsys.readouterr().err == ""
    data = json.loads(out.read_text())
    assert {"natural_frequencies_hz", "mode_shapes", "rigid_body_mode", "coordinates", "campbell"} <= set(data)
    f = data["natural_frequencies_hz"]
    assert len(f) == 4 and f == sorted(f) and f[0] > 0  # elastic modes only; rigid-body mode apart
    assert data["rigid_body_mode"]["frequency_hz"] == 0.0
    assert np.array(data["mode_shapes"]).shape == (4, 5)
    assert data["coordinates"] == ["theta_1", "theta_2", "theta_3", "theta_4", "psi"]
    crossings = data["campbell"]["crossings"]
    assert data["campbell"]["orders"] == [0.5 * k for k in range(1, 25)]
    assert len(crossings) == 4 * 24
    c = crossings[0]  # the lowest crossing speed: mode 1 and order 12
    assert (c["mode"], c["order"]) == (1, 12.0)
    assert c["speed_rad_s"] == pytest.approx(2 * math.pi * f[0] / 12, rel=1e-12)
    assert c["speed_rpm"] == pytest.approx(60 * f[0] / 12, rel=1e-12)
    assert png.stat().st_size > 10_000


def test_modes_rigid_config_exit_2():
    proc = _run(["modes", str(RIGID)])
    assert proc.returncode == 2
    _one_line(proc.stderr, "no flexible chain", "rigid")
    assert proc.stdout == ""


def test_modes_bad_max_speed(capsys):
    assert main(["modes", str(FLEXIBLE), "--max-speed", "-5"]) == 2
    _one_line(capsys.readouterr().err, "--max-speed")


# ---------------------------------------------------------------------------------------------
# library errors name the argument; the command line names the flag


def test_batch_jobs_error_names_the_argument_and_the_flag(tmp_path, capsys):
    from enginedyn import load_config
    from enginedyn.batch import identify_batch
    from enginedyn.errors import InputError

    with pytest.raises(InputError, match=r"^jobs: need at least 1, got 0$"):
        identify_batch(load_config(RIGID), tmp_path, jobs=0)
    assert main(["identify", str(RIGID), str(tmp_path), "--jobs", "0", "--no-progress"]) == 2
    assert capsys.readouterr().err == "enginedyn: error: --jobs: need at least 1, got 0\n"
