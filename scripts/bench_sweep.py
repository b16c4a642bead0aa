"""Benchmark: 200 points of the p_eff branch from 1 to 10 bar, rigid and flexible four-cylinder.

Prints the wall time, the number of points, the cost per point and its ratio to one steady
solve after the build (measured in the same run). The comparison with AUTO-07p is
scripts/bench_auto.py.

    python scripts/bench_sweep.py [--max-points N]
"""

import argparse
import time
from pathlib import Path

import enginedyn

ROOT = Path(__file__).resolve().parents[1]
KEY = "operating_point.mean_effective_pressure"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-points", type=int, default=200)
    args = parser.parse_args()
    print(f"{'config':26s} {'points':>7s} {'wall [s]':>9s} {'per point [ms]':>15s} {'one solve [ms]':>15s} {'ratio':>6s} {'last [bar]':>10s}  end")
    for name in ("four_cylinder_rigid", "four_cylinder_flexible"):
        model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{name}.yaml"))
        enginedyn.steady_state(model)  # build
        t0 = time.perf_counter()
        enginedyn.steady_state(model)
        solve = time.perf_counter() - t0
        t0 = time.perf_counter()
        branch = enginedyn.continuation(model, KEY, 1e5, 1e6, max_points=args.max_points, progress=False)
        wall = time.perf_counter() - t0
        per = wall / len(branch.points)
        print(f"{name:26s} {len(branch.points):7d} {wall:9.1f} {per * 1e3:15.1f} {solve * 1e3:15.1f} {per / solve:6.2f} {branch.points[-1]['value'] / 1e5:10.3f}  {branch.end}")


if __name__ == "__main__":
    main()
