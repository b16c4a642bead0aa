"""Benchmark: 200 points of the p_eff branch from 1 to 10 bar, rigid and flexible four-cylinder.

Prints the wall and CPU time, the number of points, the cost per point and its ratio to one
steady solve after the build (measured in the same run). With several ``--intervals`` (the
config's ``solver.intervals``; the flexible mesh adds a boundary on every kink) it also prints
the exponent of the CPU time per point fitted against the number of mesh intervals K (least
squares in log-log). The time of a branch includes its first point, a steady solve by IPOPT. The comparison with AUTO-07p is scripts/bench_auto.py.

    python scripts/bench_sweep.py [--max-points N] [--intervals 64[,128,...]] [--configs rigid,flexible]
"""

import argparse
import time
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.solvers.periodic import steady_solver

ROOT = Path(__file__).resolve().parents[1]
KEY = "operating_point.mean_effective_pressure"
CONFIGS = {"rigid": "four_cylinder_rigid", "flexible": "four_cylinder_flexible"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-points", type=int, default=200)
    parser.add_argument("--intervals", default="64", help="comma-separated solver.intervals")
    parser.add_argument("--configs", default="rigid,flexible", help="comma-separated: rigid, flexible")
    args = parser.parse_args()
    counts = [int(v) for v in args.intervals.split(",")]
    print(f"{'config':26s} {'intervals':>9s} {'K':>5s} {'points':>7s} {'wall [s]':>9s} {'per point [ms]':>15s} {'CPU [ms]':>9s}"
          f" {'one solve [ms]':>15s} {'ratio':>6s} {'last [bar]':>10s}  end")
    for name in (CONFIGS[c] for c in args.configs.split(",")):
        cpu_per_point, mesh_sizes = [], []
        for intervals in counts:
            config = enginedyn.load_config(ROOT / "configs" / f"{name}.yaml", {"solver.intervals": intervals})
            model = enginedyn.build_model(config)
            enginedyn.steady_state(model)  # build
            enginedyn.continuation(model, KEY, 1e5, 1e6, max_points=2, progress=False)  # build the branch solver
            t0 = time.perf_counter()
            enginedyn.steady_state(model)
            solve = time.perf_counter() - t0
            t0, c0 = time.perf_counter(), time.process_time()
            branch = enginedyn.continuation(model, KEY, 1e5, 1e6, max_points=args.max_points, progress=False)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            per = wall / len(branch.points)
            mesh_sizes.append(steady_solver(model).colloc.intervals)
            cpu_per_point.append(cpu / len(branch.points))
            print(f"{name:26s} {intervals:9d} {mesh_sizes[-1]:5d} {len(branch.points):7d} {wall:9.1f} {per * 1e3:15.1f} "
                  f"{cpu_per_point[-1] * 1e3:9.1f} {solve * 1e3:15.1f} {per / solve:6.2f} "
                  f"{branch.points[-1]['value'] / 1e5:10.3f}  {branch.end}")
        if len(counts) > 1:
            slope = np.polyfit(np.log(mesh_sizes), np.log(cpu_per_point), 1)[0]
            print(f"{name}: CPU per point ~ K^{slope:.2f} (K = {mesh_sizes[0]}..{mesh_sizes[-1]})")


if __name__ == "__main__":
    main()
