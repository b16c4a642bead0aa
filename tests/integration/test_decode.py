"""Decoding raw crank-sensor recordings: round trips on synthetic VR, Hall and edge-log recordings
of a rigid and a flexible engine at steady speed, in a run-up and a coast-down; wheels 60-2,
36-1, 36-2-1; glitches, bounce, a missing edge, a weak tooth; text formats; bad recordings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from enginedyn import InputError, load_config, simulate, steady_state
from enginedyn.cli import main
from enginedyn.io.files import write_csv
from enginedyn.io.traces import read_trace
from enginedyn.sensors.decode import decode, decode_edges
from enginedyn.sensors.raw_io import RawRecording, read_raw
from enginedyn.sensors.synthetic import Motion, raw_recording
from enginedyn.sensors.wheel import CrankWheel
from tests.cli_helpers import one_line, run_cli

ROOT = Path(__file__).resolve().parents[2]
RIGID = ROOT / "configs" / "four_cylinder_rigid_idle.yaml"
FLEXIBLE = ROOT / "configs" / "four_cylinder_flexible_idle.yaml"


@pytest.fixture(scope="module")
def rigid():
    return Motion.steady(steady_state(load_config(RIGID)), 3.3, start_deg=100.0)


@pytest.fixture(scope="module")
def flexible():
    return Motion.steady(steady_state(load_config(FLEXIBLE)), 2.4, start_deg=500.0)


@pytest.fixture(scope="module")
def run_up():
    """30 -> 300 rad/s in 0.8 s: the VR amplitude grows tenfold."""
    config = load_config(RIGID, {"operating_point.mean_effective_pressure": "4 bar"})
    return Motion.history(simulate(config, duration=0.8, initial_speed=30.0, dt=1e-4, progress=False))


@pytest.fixture(scope="module")
def coast_down():
    """The flexible engine without combustion from 400 rad/s: amplitude falling with speed."""
    config = load_config(FLEXIBLE, {"operating_point.mean_effective_pressure": 0.0})
    return Motion.history(simulate(config, duration=0.5, initial_speed=400.0, dt=1e-4, progress=False))


def _record(rec: dict, kind: str) -> RawRecording:
    cols = rec["columns"]
    return RawRecording(kind="edges" if kind == "edges" else "analog", names=list(cols), columns=cols, source=kind)


def _errors(decoded, rec) -> tuple[np.ndarray, np.ndarray]:
    """Decoded edge time minus the nearest true edge's [s], and the index of that edge."""
    truth = rec["edge_times"]
    t = decoded.edge_times
    j = np.clip(np.searchsorted(truth, t), 1, truth.size - 1)
    near = np.where(np.abs(truth[j] - t) < np.abs(truth[j - 1] - t), j, j - 1)
    return t - truth[near], near


def _check_round_trip(decoded, rec, tolerance_s: float) -> None:
    """Every edge of the trace is a true edge to ``tolerance_s``, at its true crank angle, and
    the trace holds every true edge of its span."""
    err, near = _errors(decoded, rec)
    assert np.abs(err).max() < tolerance_s
    assert np.unique(near).size == near.size  # one decoded edge per true edge
    span = ((rec["edge_times"] >= decoded.edge_times[0] - tolerance_s)
            & (rec["edge_times"] <= decoded.edge_times[-1] + tolerance_s))
    assert near.size == int(span.sum())
    angle = decoded.trace.crank_angle_deg % 720.0
    truth = rec["edge_angle_deg"][near] % 720.0
    if decoded.trace.phase_known:
        np.testing.assert_allclose(angle, truth, atol=1e-9)
    else:  # the phase is either
        assert np.allclose(angle, truth, atol=1e-9) or np.allclose((angle + 360.0) % 720.0, truth, atol=1e-9)


@pytest.mark.parametrize("kind, tolerance", [("analog", 2e-6), ("hall", 4e-6), ("edges", 1.01e-6)])
def test_steady_rigid_round_trip(rigid, kind, tolerance):
    """VR at 50 kHz (tooth period 0.6 ms): edges to 2 us (noise 10 mV on 3.4 V); Hall with 5 us rise
    time: to 4 us (linear interpolation of the rise); an edge log with a 1 us timer: to the tick,
    three bounces rejected; the cam at 90 deg fixes the phase."""
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), kind, sample_rate=1e6 if kind == "edges" else 50e3,
                        cam_deg=90.0, seed=1)
    out = decode(_record(rec, kind), "60-2", cam_channel=3)
    _check_round_trip(out, rec, tolerance)
    d = out.diagnostics
    assert d["phase_known"] and d["cam"]["disagree"] == 0
    assert d["revolutions"] == 5 and d["edges_inserted"]["count"] == 0 and d["edges_removed"]["count"] == 0
    assert d["edges_rejected"]["count"] == (3 if kind == "edges" else 0)
    assert d["start_angle_deg"] == 360.0  # the recording starts at 100 deg: the first whole revolution at 360
    assert d["speed_mean_rad_s"] == pytest.approx(170.0, rel=2e-3)


def test_flexible_vr_with_tdc_offset_and_unknown_phase(flexible):
    """Tooth 0 sits 40 deg before TDC (--tdc-offset-deg 40); without a cam the phase is unknown."""
    rec = raw_recording(flexible, CrankWheel.parse("60-2"), "analog", sample_rate=50e3, tdc_offset_deg=40.0, seed=2)
    out = decode(_record(rec, "analog"), "60-2", tdc_offset_deg=40.0)
    _check_round_trip(out, rec, 2e-6)
    assert not out.trace.phase_known and out.diagnostics["phase_known"] is False
    assert out.trace.crank_angle_deg[0] % 360.0 == pytest.approx(320.0)


def test_run_up_vr_amplitude_tenfold(run_up):
    """Run-up 30 -> 300 rad/s: amplitude 0.6 -> 6 V; every edge found to 3 us."""
    rec = raw_recording(run_up, CrankWheel.parse("60-2"), "analog", sample_rate=50e3, cam_deg=200.0, noise=0.005, seed=3)
    out = decode(_record(rec, "analog"), "60-2", cam_channel="cam_V", cam_deg=200.0)
    _check_round_trip(out, rec, 3e-6)
    d = out.diagnostics
    assert d["amplitude_max"] / d["amplitude_min"] > 6  # amplitude follows speed
    assert d["speed_min_rad_s"] < 80 and d["speed_max_rad_s"] > 280
    assert d["edges_inserted"]["count"] == 0 and d["revolutions"] >= 18


def test_coast_down_edges_36_1(coast_down):
    """Coast-down of the flexible engine, a 36-1 wheel, an edge log with bounce."""
    rec = raw_recording(coast_down, CrankWheel.parse("36-1"), "edges", sample_rate=1e6, bounces=5, seed=4)
    out = decode(_record(rec, "edges"), "36-1")
    _check_round_trip(out, rec, 1.01e-6)
    d = out.diagnostics
    assert d["edges_rejected"]["count"] == 5 and d["edges_inserted"]["count"] == 0
    assert d["speed_max_rad_s"] > 1.2 * d["speed_min_rad_s"]


@pytest.mark.parametrize("kind", ["analog", "edges"])
@pytest.mark.parametrize("which", ["rigid", "flexible", "run_up", "coast_down"])
def test_round_trips_steady_and_transient(request, which, kind):
    """Every engine and speed history, as a VR recording at 50 kHz (edges to 3 us) and as an edge
    log with a 1 us timer and three bounces (to the tick); the VR amplitude follows the speed."""
    motion = request.getfixturevalue(which)
    rec = raw_recording(motion, CrankWheel.parse("60-2"), kind, sample_rate=1e6 if kind == "edges" else 50e3,
                        noise=0.005, seed=20)
    out = decode(_record(rec, kind), "60-2")
    _check_round_trip(out, rec, 1.01e-6 if kind == "edges" else 3e-6)
    d = out.diagnostics
    assert d["edges_rejected"]["count"] == (3 if kind == "edges" else 0) and d["edges_inserted"]["count"] == 0
    if kind == "analog" and which in ("run_up", "coast_down"):
        # the amplitude range (over all edges, the trace starts at the first whole revolution) spans the speed's
        assert d["amplitude_max"] / d["amplitude_min"] > 0.9 * d["speed_max_rad_s"] / d["speed_min_rad_s"] > 1.1


def test_multi_gap_wheel_36_2_1(rigid):
    wheel = CrankWheel.parse("36-2-1")
    assert (wheel.positions, wheel.teeth, wheel.gap_count) == (36, 33, 2)
    rec = raw_recording(rigid, wheel, "analog", sample_rate=50e3, seed=5)
    out = decode(_record(rec, "analog"), "36-2-1")
    _check_round_trip(out, rec, 2e-6)
    auto = decode(_record(rec, "analog"), "auto")
    assert auto.diagnostics["wheel_detected"] == "36-2-1"
    _check_round_trip(auto, rec, 2e-6)


def test_weak_tooth_reads_60_3_and_is_repaired_as_60_2(rigid):
    """The tooth after the gap barely shows (gain 0.15 < the hysteresis 0.25): the wheel reads as
    60-3; decoded as 60-2 that edge is inserted every revolution, to the interpolation accuracy."""
    gains = np.ones(58)
    gains[0] = 0.15
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "analog", sample_rate=50e3, gains=gains, seed=6)
    auto = decode(_record(rec, "analog"), "auto")
    assert auto.diagnostics["wheel_detected"] == "60-3"
    out = decode(_record(rec, "analog"), "60-2")
    d = out.diagnostics
    assert d["edges_inserted"]["count"] == d["revolutions"] + 1  # tooth 0 of every revolution and the last
    err, near = _errors(out, rec)
    inserted = np.isin(out.edge_times, out.inserted)
    assert np.abs(err[~inserted]).max() < 2e-6
    # interpolated across 24 deg of a rippling speed: to 1 % of a tooth period
    assert np.abs(err[inserted]).max() < 0.01 * 6e-4
    _check_round_trip(out, rec, 0.01 * 6e-4)


def test_glitches_and_one_missing_edge(rigid):
    """Edge times with one edge taken out, two glitches mid-tooth and a bounce burst."""
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "edges", sample_rate=1e6, bounces=0, seed=7)
    truth = rec["edge_times"]
    lost = 150
    period = np.median(np.diff(truth))
    glitches = [truth[40] + 0.45 * period, truth[260] + 0.6 * period]
    bounce = [truth[200] + 2e-6, truth[200] + 4e-6]
    times = np.sort(np.concatenate([np.delete(truth, lost), glitches, bounce]))
    out = decode_edges(times, "60-2")
    d = out.diagnostics
    assert d["edges_rejected"]["count"] == 2
    assert d["edges_removed"]["count"] == 2
    assert d["edges_inserted"]["count"] == 1
    assert d["edges_inserted"]["times_s"][0] == pytest.approx(truth[lost], abs=0.01 * period)
    np.testing.assert_allclose(sorted(d["edges_removed"]["times_s"]), glitches)
    _check_round_trip(out, rec, 0.01 * period)


def test_revolution_with_too_many_repairs_is_dropped(rigid):
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "edges", sample_rate=1e6, bounces=0, seed=8)
    truth = rec["edge_times"]
    # four edges lost in the last whole revolution (1800-2160 deg): it is dropped, the trace keeps the first four
    last = np.flatnonzero((rec["edge_angle_deg"] > 1800.0) & (rec["edge_angle_deg"] < 2160.0))
    times = np.delete(truth, last[[5, 15, 25, 35]])
    out = decode_edges(times, "60-2", max_repairs=2)
    d = out.diagnostics
    assert len(d["revolutions_dropped"]) == 1 and d["revolutions"] == 4
    assert d["revolutions_dropped"][0]["reason"] == "4 repairs"
    assert out.edge_times[-1] == pytest.approx(truth[last[0] - 1])


def test_text_formats_decimal_comma_tab_whitespace(tmp_path, rigid):
    """The same VR recording as comma CSV with header, semicolon + decimal comma, tab without a
    header and whitespace: the same edges; MDF4 too."""
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "analog", sample_rate=20e3, seed=9, cam_deg=100.0)
    cols = rec["columns"]
    data = np.column_stack([cols["time_s"], cols["crank_V"], cols["cam_V"]])
    csv = tmp_path / "rec.csv"
    write_csv(csv, cols)
    lines = [f"{a:.9f};{b:.6f};{c:.1f}".replace(".", ",") for a, b, c in data]
    semi = tmp_path / "rec_semicolon.txt"
    semi.write_text("# DAQ export\nZeit;Kurbel;Nocke\n" + "\n".join(lines) + "\n")
    tab = tmp_path / "rec.tsv"
    tab.write_text("\n".join(f"{a:.9f}\t{b:.6f}\t{c:.1f}" for a, b, c in data) + "\n")
    white = tmp_path / "rec.dat"
    white.write_text("\n".join(f"  {a:.9f}   {b:.6f} {c:.1f}" for a, b, c in data) + "\n")
    results = {}
    for path in (csv, semi, tab, white):
        raw = read_raw(path)
        assert raw.kind == "analog" and len(raw.names) == 3
        results[path.name] = decode(path, "60-2", cam_channel=3)
    assert read_raw(semi).fmt == {"separator": "semicolon", "decimal": ",", "header": True}
    assert read_raw(tab).fmt == {"separator": "tab", "decimal": ".", "header": False}
    assert read_raw(white).fmt["separator"] == "whitespace"
    assert decode(semi, "60-2", channel="Kurbel", cam_channel="Nocke").diagnostics["channel"] == "Kurbel"
    reference = results["rec.csv"].edge_times
    for name, out in results.items():
        np.testing.assert_allclose(out.edge_times, reference, atol=2e-8, err_msg=name)
        assert out.trace.phase_known
    _check_round_trip(results["rec.csv"], rec, 4e-6)  # 20 kHz: 30 samples per tooth


def test_mdf4_and_edge_times_column(tmp_path, rigid):
    from asammdf import MDF, Signal

    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "analog", sample_rate=20e3, seed=10)
    cols = rec["columns"]
    mdf = MDF(version="4.10")
    mdf.append([Signal(cols["crank_V"], cols["time_s"], name="crank_V", unit="V")])
    path = Path(mdf.save(tmp_path / "rec.mf4", overwrite=True))
    out = decode(path, "60-2")
    assert out.diagnostics["format"] == "analog"
    d = out.diagnostics  # the short keys other tools read
    assert (d["edges"], d["rejected"], d["inserted"], d["mean_speed"]) == (
        d["edges_found"], d["edges_rejected"]["count"], d["edges_inserted"]["count"], d["speed_mean_rad_s"])
    _check_round_trip(out, rec, 4e-6)
    times = tmp_path / "edges.txt"
    times.write_text("\n".join(f"{v:.9f}" for v in rec["edge_times"]) + "\n")
    assert read_raw(times).kind == "times"
    _check_round_trip(decode(times, "60-2"), rec, 1e-8)


def _bad(tmp_path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _csv(t, x) -> str:
    return "time_s,crank_V\n" + "\n".join(f"{a:.9f},{b:.6f}" for a, b in zip(t, x)) + "\n"


def test_bad_recordings_exit_2_with_the_problem(tmp_path, rigid, capsys):
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "analog", sample_rate=20e3, seed=11)
    t, x = rec["columns"]["time_s"], rec["columns"]["crank_V"]
    back = t.copy()
    back[500] = back[498]
    gapless = raw_recording(rigid, CrankWheel.parse("60"), "edges", sample_rate=1e6, bounces=0)["edge_times"]
    cases = {
        "flat.csv": (_csv(t, np.full(t.size, 0.3)), "flat"),
        "clipped.csv": (_csv(t, np.clip(x, -2.0, 2.0)), "clipped"),
        "backwards.csv": (_csv(back, x), "goes backwards at data row 501"),
        "short.csv": (_csv(t[:2000], x[:2000]), "too few revolutions"),
        "nogap.txt": ("\n".join(f"{v:.9f}" for v in gapless) + "\n", "no gap found"),
        "text.csv": (_csv(t, x).replace("\n0.01", "\nabc", 1), "not a number"),
    }
    # a 36-1 recording decoded as 60-2: the tooth count fits no such wheel
    other = raw_recording(rigid, CrankWheel.parse("36-1"), "edges", sample_rate=1e6, bounces=0)["edge_times"]
    cases["wheel.txt"] = ("\n".join(f"{v:.9f}" for v in other) + "\n", "fits no wheel 60-2")
    for name, (text, expect) in cases.items():
        with pytest.raises(InputError, match=expect):
            decode(_bad(tmp_path, name, text), "60-2")
    # on the command line: exit 2, one line naming the flag, nothing written
    for name, expect in (("clipped.csv", "--channel crank_V: clipped: "), ("wheel.txt", "looks like 36-1"),
                         ("backwards.csv", "data row 501")):
        out = tmp_path / f"{name}.trace.csv"
        code = main(["decode", str(tmp_path / name), "--wheel", "60-2", "--out", str(out), "--json", str(out) + ".json"])
        assert code == 2, name
        one_line(capsys.readouterr().err, expect)
        assert not out.exists() and not Path(str(out) + ".json").exists()
    res = run_cli(["decode", str(tmp_path / "flat.csv"), "--out", str(tmp_path / "flat.trace.csv")])  # the console script
    assert res.returncode == 2
    one_line(res.stderr, "flat")


def test_cli_decode_writes_trace_json_and_plot(tmp_path, rigid, capsys):
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "edges", sample_rate=1e6, cam_deg=90.0, bounces=2, seed=12)
    path = tmp_path / "log.csv"
    write_csv(path, rec["columns"])
    out, diag, png = tmp_path / "trace.csv", tmp_path / "diag.json", tmp_path / "diag.png"
    assert main(["decode", str(path), "--wheel", "60-2", "--out", str(out), "--cam-channel", "3",
                 "--json", str(diag), "--plot", str(png)]) == 0
    trace = read_trace(out)
    summary = json.loads(diag.read_text())
    assert summary["format"] == "edges" and summary["edges_rejected"]["count"] == 2
    assert trace.phase_known and trace.crank_angle_deg.size == summary["rows"] == 5 * 58 + 1
    assert png.stat().st_size > 10_000
    stdout = json.loads(capsys.readouterr().out)
    assert stdout["revolutions"] == 5


def test_wheel_names_and_angle_lists():
    w = CrankWheel.parse("60-2")
    assert (w.positions, w.teeth, math.degrees(w.pitch)) == (60, 58, 6.0)
    assert CrankWheel.parse("12-1").teeth == 11
    angles = CrankWheel.parse(",".join(str(a) for a in [0, *range(30, 360, 10)]))  # 36-2 with its gap before 30
    assert (angles.positions, angles.teeth, angles.tooth_angles_deg[1]) == (36, 34, 10.0)
    assert CrankWheel.from_present(36, angles.present).name == "36-2"
    explicit = CrankWheel.from_angles([0, 10, 20.1, 30, 40, 70, 80])  # gap 40 -> 70, nominal angles kept
    assert explicit.tooth_angles_deg[0] == 0.0 and explicit.positions == 36 and explicit.present[1] == 1
    with pytest.raises(InputError, match="regular grid"):
        CrankWheel.from_angles([0, 10, 15, 27])
    with pytest.raises(InputError, match="POSITIONS-MISSING"):
        CrankWheel.parse("sixty")
    assert CrankWheel.from_present(60, range(57)).name == "60-3"


def test_oscilloscope_export_with_a_unit_row_and_over_range_markers(tmp_path, rigid):
    """An oscilloscope's CSV: a header, a row of units (time in ms), a blank line; an over-range
    sample written as the infinity sign is a clipped channel."""
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "analog", sample_rate=20e3, seed=13)
    t, x = rec["columns"]["time_s"], rec["columns"]["crank_V"]
    rows = [f"{a * 1e3:.6f},{b:.5f}" for a, b in zip(t, x)]
    path = tmp_path / "scope.csv"
    path.write_text("Time,Channel A\n(ms),(V)\n\n" + "\n".join(rows) + "\n")
    out = decode(path, "60-2")
    _check_round_trip(out, rec, 4e-6)
    rows[700] = rows[700].split(",")[0] + ",∞"
    path.write_text("Time,Channel A\n(ms),(V)\n\n" + "\n".join(rows) + "\n")
    with pytest.raises(InputError, match=r"clipped: over-range marker at data row 701 \(t = 0.035 s\)"):
        decode(path, "60-2")


def test_daq_preamble_and_time_not_in_seconds(tmp_path, rigid):
    """Lines of a DAQ's preamble before the header are skipped; a time column in ms without its
    unit gives an implausible speed and is refused."""
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "edges", sample_rate=1e6, bounces=0, seed=14)
    times = rec["edge_times"]
    path = tmp_path / "logger.txt"
    path.write_text("Logger XY export\nDate: 2026-12-17\tRate: 1 MHz\n\nt\n" + "\n".join(f"{v:.7f}" for v in times) + "\n")
    raw = read_raw(path)
    assert (raw.kind, raw.names, raw.columns["t"].size) == ("times", ["t"], times.size)
    _check_round_trip(decode(path, "60-2"), rec, 1e-7)
    path.write_text("t\n" + "\n".join(f"{v * 1e3:.4f}" for v in times) + "\n")
    with pytest.raises(InputError, match="is the time in seconds"):
        decode(path, "60-2")
    path.write_text("t [ms]\n" + "\n".join(f"{v * 1e3:.4f}" for v in times) + "\n")
    _check_round_trip(decode(path, "60-2"), rec, 1e-7)
    path.write_text("t\n" + "\n".join(f"{v:.7f}" for v in times[:100]) + "\nx12\n")
    with pytest.raises(InputError, match=r"data row 101 \(line 102\), column 't': not a number"):
        read_raw(path)


@pytest.mark.parametrize("name", ["12-1", "36-1"])
def test_few_teeth_in_a_run_up_with_a_large_ripple(run_up, name):
    """A 12-1 wheel (30 deg pitch) while the speed ripples by tens of percent at low speed: no edge
    taken for extra or missing."""
    rec = raw_recording(run_up, CrankWheel.parse(name), "edges", sample_rate=1e6, bounces=0, seed=21)
    out = decode(_record(rec, "edges"), name)
    _check_round_trip(out, rec, 1.01e-6)
    d = out.diagnostics
    assert d["edges_inserted"]["count"] == d["edges_removed"]["count"] == 0 and not d["revolutions_dropped"]
    assert decode(_record(rec, "edges"), "auto").diagnostics["wheel_detected"] == name


def test_vr_spike_glitches_are_removed(rigid):
    """Two bipolar spikes (ignition interference) between teeth of a VR signal: each makes an
    extra edge, removed; the other edges stay to 2 us."""
    rec = raw_recording(rigid, CrankWheel.parse("60-2"), "analog", sample_rate=50e3, seed=22)
    x = rec["columns"]["crank_V"].copy()
    t = rec["columns"]["time_s"]
    truth = rec["edge_times"]
    spikes = []
    for i in (80, 200):
        mid = 0.5 * (truth[i] + truth[i + 1])  # between two teeth
        j = int(np.searchsorted(t, mid))
        x[j], x[j + 1] = -3.0, 3.0
        spikes.append(t[j])
    cols = dict(rec["columns"], crank_V=x)
    out = decode(RawRecording(kind="analog", names=list(cols), columns=cols, source="spikes"), "60-2")
    d = out.diagnostics
    assert d["edges_removed"]["count"] + d["edges_rejected"]["count"] == 2
    _check_round_trip(out, rec, 2e-6)
