"""Benchmark: CPU time per step of a fold curve against a branch step (docs/continuation.md, "Fold curves").

The soft-coupling config: its branch from 6 to 4 bar (``continuation``) and the fold of it
continued in the shaft stiffness from 500 to 1500 N m/rad (``continue_special_point``), in one
run per interval count. Every call of ``Tracer.step`` (branch) and ``FoldTracer.step`` (fold
curve) is timed in CPU time; the table has their medians and ratio, the points and the CPU time
of each whole run.

    python scripts/bench_fold_curve.py [--intervals 32[,64,...]]
"""

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.solvers.branch_tracer import Tracer
from enginedyn.solvers.fold_curve import FoldTracer

ROOT = Path(__file__).resolve().parents[1]
KEY = "operating_point.mean_effective_pressure"
STEPS: dict[str, list[float]] = defaultdict(list)


def timed(cls: type, name: str) -> None:
    """Record the CPU time of every call of ``cls.step`` under ``name``."""
    step = cls.step

    def wrapper(*args, **kwargs):
        c0 = time.process_time()
        try:
            return step(*args, **kwargs)
        finally:
            STEPS[name].append(time.process_time() - c0)

    cls.step = wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", default="32,64", help="comma-separated solver.intervals")
    args = parser.parse_args()
    timed(Tracer, "branch")
    timed(FoldTracer, "fold")
    print(f"{'intervals':>9s} {'branch pts':>10s} {'CPU [s]':>8s} {'step [ms]':>9s} {'curve pts':>9s} {'CPU [s]':>8s} "
          f"{'step [ms]':>9s} {'ratio':>6s}")
    for intervals in (int(v) for v in args.intervals.split(",")):
        config = enginedyn.load_config(ROOT / "configs" / "single_cylinder_soft_coupling.yaml",
                                       {"solver.intervals": intervals})
        model = enginedyn.build_model(config)
        STEPS.clear()
        c0 = time.process_time()
        branch = enginedyn.continuation(model, KEY, 6e5, 4e5, progress=False)
        c1 = time.process_time()
        branch_steps = list(STEPS["branch"])
        STEPS.clear()
        curve = enginedyn.continue_special_point(model, branch, 1, "crankshaft.output_stiffness", 500.0, 1500.0,
                                                 progress=False)
        c2 = time.process_time()
        b, f = float(np.median(branch_steps)), float(np.median(STEPS["fold"]))
        print(f"{intervals:9d} {len(branch.points):10d} {c1 - c0:8.2f} {b * 1e3:9.1f} {len(curve.points):9d} "
              f"{c2 - c1:8.2f} {f * 1e3:9.1f} {f / b:6.2f}")


if __name__ == "__main__":
    main()
