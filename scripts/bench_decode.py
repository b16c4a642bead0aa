"""Benchmark: decoding a raw VR recording, 10 million samples (100 s at 100 kHz).

The rigid idle engine's steady state (170 rad/s) as a VR sensor on a 60-2 wheel gives it,
noise 10 mV on about 3.4 V, in memory (the file reading is timed apart). Timed, best of
``--repeat``:
  baseline - numpy's plain threshold crossing of the same signal at its median
             (``flatnonzero((x[:-1] < c) & (x[1:] >= c))``, no hysteresis, no interpolation)
  edges    - the edges (amplitude-following hysteresis, centre refined, sub-sample timing)
  decode   - edges + gap, tooth indexing, repair, phase: the speed trace
and the throughput [samples/s] and the ratio to the baseline; the edge times are checked
against the truth.

    python scripts/bench_decode.py [--seconds 100] [--rate 100e3] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.sensors.decode import decode
from enginedyn.sensors.edges import analog_edges
from enginedyn.sensors.raw_io import RawRecording
from enginedyn.sensors.synthetic import Motion, raw_recording
from enginedyn.sensors.wheel import CrankWheel

ROOT = Path(__file__).resolve().parents[1]


def best(f, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=100.0, help="recording length [s] (default 100)")
    parser.add_argument("--rate", type=float, default=100e3, help="sample rate [Hz] (default 100 kHz)")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs, the best kept (default 3)")
    args = parser.parse_args()
    orbit = enginedyn.steady_state(enginedyn.load_config(ROOT / "configs" / "four_cylinder_rigid_idle.yaml"))
    cycles = args.seconds * orbit.mean_speed / (4 * np.pi)
    t0 = time.perf_counter()
    rec = raw_recording(Motion.steady(orbit, cycles, start_deg=100.0), CrankWheel.parse("60-2"), "analog",
                        sample_rate=args.rate, noise=0.01, seed=1)
    cols = rec["columns"]
    x, t = cols["crank_V"], cols["time_s"]
    print(f"signal: {x.size:,} samples ({t[-1] - t[0]:.1f} s at {args.rate:g} Hz), {rec['edge_times'].size:,} edges; "
          f"generated in {time.perf_counter() - t0:.1f} s")
    raw = RawRecording(kind="analog", names=list(cols), columns=cols, source="bench")

    def baseline():
        c = np.median(x)
        return np.flatnonzero((x[:-1] < c) & (x[1:] >= c))

    t_base, crossings = best(baseline, args.repeat)
    t_edges, found = best(lambda: analog_edges(t, x), args.repeat)
    t_decode, out = best(lambda: decode(raw, "60-2"), args.repeat)
    truth = rec["edge_times"]
    j = np.clip(np.searchsorted(truth, out.edge_times), 1, truth.size - 1)
    err = np.minimum(np.abs(truth[j] - out.edge_times), np.abs(truth[j - 1] - out.edge_times))
    print(f"baseline threshold crossing: {t_base:.3f} s ({x.size / t_base / 1e6:.0f} M samples/s), "
          f"{crossings.size:,} crossings (noise makes extra ones)")
    print(f"edges:  {t_edges:.3f} s ({x.size / t_edges / 1e6:.1f} M samples/s), {found.times.size:,} edges, "
          f"{t_edges / t_base:.1f}x the baseline")
    print(f"decode: {t_decode:.3f} s ({x.size / t_decode / 1e6:.1f} M samples/s), {out.diagnostics['revolutions']:,} "
          f"revolutions, {t_decode / t_base:.1f}x the baseline; edge times vs truth: max {err.max() * 1e6:.2f} us, "
          f"rms {np.sqrt(np.mean(err**2)) * 1e6:.2f} us")


if __name__ == "__main__":
    main()
