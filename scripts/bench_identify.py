"""Benchmark: misfire identification, one trace and a batch, serial and with --jobs 2.

For the rigid and the flexible idle engine (60-2 wheel, 0.05 deg tooth errors, 0.1 % noise,
4 cycles, levels 0.3 / 0.1 / 0.5 / 0.2), in one run:
  build  - the first identification (compiles the NLP, cold steady start)
  one    - one identification after that (median over 10 traces; wall and CPU time)
  batch  - `enginedyn identify CONFIG DIR` over N traces with --jobs 1 and --jobs 2
           (wall time, including the worker start-up and building in every worker)
and prints the speed-up of --jobs 2.

    python scripts/bench_identify.py [--traces N]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import enginedyn
from enginedyn.batch import identify_batch
from enginedyn.io.traces import validate_trace, write_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers.identify import identify_misfire

ROOT = Path(__file__).resolve().parents[1]
TRUTH = {"operating_point.misfire": [0.3, 0.1, 0.5, 0.2]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--traces", type=int, default=100, help="traces in the batch (default 100)")
    args = parser.parse_args()
    rows = []
    for name in ("four_cylinder_rigid_idle", "four_cylinder_flexible_idle"):
        config = enginedyn.load_config(ROOT / "configs" / f"{name}.yaml")
        truth = enginedyn.build_model(config.with_overrides(TRUTH))
        orbit = enginedyn.steady_state(truth)
        columns = [synthetic_trace(orbit, cycles=4, noise_rel=1e-3, tooth_error_deg=0.05, seed=s)
                   for s in range(args.traces)]
        model = enginedyn.build_model(config)
        t0 = time.perf_counter()
        previous = identify_misfire(model, validate_trace(columns[0]), tooth_error_deg=0.05)
        build = time.perf_counter() - t0
        times, cpu = [], []
        for c in columns[1:11]:  # each started from the fit before, as a batch worker does
            t0, c0 = time.perf_counter(), time.process_time()
            previous = identify_misfire(model, validate_trace(c), tooth_error_deg=0.05, guess=previous)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        one = statistics.median(times)
        walls = {}
        with tempfile.TemporaryDirectory() as tmp:
            for i, c in enumerate(columns):
                write_trace(Path(tmp) / f"trace_{i:03d}.csv", {k: c[k] for k in ("crank_angle_deg", "speed_rad_s", "time_s")})
            for jobs in (1, 2):
                t0 = time.perf_counter()
                report = identify_batch(config, tmp, out=Path(tmp) / f"out{jobs}", jobs=jobs, progress=False)
                walls[jobs] = time.perf_counter() - t0
                if report.failed or report.bad_input:
                    print(f"  warning: {report.failed} failed, {report.bad_input} bad (see {report.summary_csv})")
                    for line in open(report.summary_csv).read().splitlines()[1:]:
                        if ",ok," not in line:
                            print("   ", line[:300])
        rows.append((name, build, one, walls[1], walls[2]))
        print(f"{name}: first {build:.2f} s, one {1e3 * one:.0f} ms (CPU {1e3 * statistics.median(cpu):.0f} ms), batch of {args.traces}: "
              f"{walls[1]:.1f} s (--jobs 1), {walls[2]:.1f} s (--jobs 2)", flush=True)
    print()
    print(f"| config | first call [s] | one identification [ms] | batch of {args.traces}, --jobs 1 [s] | --jobs 2 [s] | speed-up |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, build, one, w1, w2 in rows:
        print(f"| {name} | {build:.2f} | {1e3 * one:.0f} | {w1:.1f} | {w2:.1f} | {w1 / w2:.2f}x |")


if __name__ == "__main__":
    main()
