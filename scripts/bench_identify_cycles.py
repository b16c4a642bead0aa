"""Benchmark: the per-cycle identification (identify --per-cycle) over 10, 100 and 1000 cycles.

The 4-cylinder rigid idle engine, a trace of its steady state with the test levels
0.3 / 0.1 / 0.5 / 0.2 (60-2 wheel, 116 edges per cycle, 0.05 deg tooth errors or as given, fitted
with that level; 0.1 % noise).
Prints per length the wall and CPU time of the whole fit (building the NLP, the Gauss–Newton
steps with the noise level, the intervals), the iterations (the Gauss–Newton steps and IPOPT's,
when it ran as their fallback), the CPU time per cycle and its
ratio to the shortest trace's (1.0 for linear growth), the peak memory of the process, and the
largest level error; then the exponent ``a`` of the least-squares fit ``cpu ~ cycles^a`` (1 for
linear growth).

    python scripts/bench_identify_cycles.py [--cycles 10 100 1000] [--tooth-error-deg 0.05]
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers.transient_fit import identify_cycles

ROOT = Path(__file__).resolve().parents[1]
TRUTH = [0.3, 0.1, 0.5, 0.2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, nargs="+", default=[10, 100, 1000], help="trace lengths (default 10 100 1000)")
    parser.add_argument("--tooth-error-deg", type=float, default=0.05, help="tooth errors of the trace and the fit (default 0.05)")
    args = parser.parse_args()
    config = enginedyn.load_config(ROOT / "configs" / "four_cylinder_rigid_idle.yaml")
    orbit = enginedyn.steady_state(config.with_overrides({"operating_point.misfire": TRUTH}))
    model = enginedyn.build_model(config)
    print(f"{'cycles':>7} {'edges':>7} {'wall [s]':>9} {'cpu [s]':>8} {'iterations':>10} {'cpu/cycle':>9} {'ratio':>6} "
          f"{'peak RSS [GB]':>13} {'max |m - truth|':>16}")
    first, cpus = None, []
    for cycles in args.cycles:
        columns = synthetic_trace(orbit, cycles=cycles, noise_rel=1e-3, tooth_error_deg=args.tooth_error_deg, seed=cycles)
        trace = validate_trace({k: columns[k] for k in ("crank_angle_deg", "speed_rad_s", "time_s")})
        t0, c0 = time.perf_counter(), time.process_time()
        result = identify_cycles(model, trace, tooth_error_deg=args.tooth_error_deg, on_failure="warn")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        per_cycle = cpu / cycles
        cpus.append(cpu)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux
        first = first or per_cycle
        error = float(np.max(np.abs(result.levels() - np.array(TRUTH))))
        print(f"{cycles:>7} {trace.speed_rad_s.size:>7} {wall:>9.2f} {cpu:>8.2f} {result.iterations:>10} {per_cycle:>9.4f} "
              f"{per_cycle / first:>6.2f} {peak:>13.2f} {error:>16.6f}", flush=True)
    if len(cpus) > 1:
        slope = np.polyfit(np.log(args.cycles), np.log(cpus), 1)[0]
        print(f"cpu ~ cycles^{slope:.2f} (least squares over {len(cpus)} lengths)")


if __name__ == "__main__":
    main()
