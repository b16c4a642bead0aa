"""Special points of branches located with error control (docs/continuation.md, "Error control"):
the fold of the soft coupling and the first period doubling of its low-damping variant, at
error tolerances 1e-6, 1e-8 and 1e-10, with the interval count reached, the estimate at the
point and the CPU time of the run.

    python scripts/branch_error_table.py
"""

from __future__ import annotations

import time
from pathlib import Path

import enginedyn

ROOT = Path(__file__).resolve().parents[1]
P_EFF = "operating_point.mean_effective_pressure"
CASES = (  # config, special point, start, stop [Pa]
    ("single_cylinder_soft_coupling.yaml", "fold", 5.14e5, 5.0e5),
    ("single_cylinder_soft_coupling_low_damping.yaml", "period_doubling", 8.45e5, 8.55e5),
)


def main() -> None:
    print(f"{'config':48s} {'point':16s} {'tolerance':>9s} {'value [Pa]':>17s} {'intervals':>9s} "
          f"{'estimate':>9s} {'CPU [s]':>8s}")
    for name, kind, start, stop in CASES:
        model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / name).with_overrides(
            {"solver.intervals": 64}))
        for tolerance in (1e-6, 1e-8, 1e-10):
            t0 = time.process_time()
            branch = enginedyn.continuation(model, P_EFF, start, stop, max_points=6, ds=0.1, error_tolerance=tolerance,
                                            progress=False)
            cpu = time.process_time() - t0
            for point in (s for s in branch.special_points if s.type == kind):
                print(f"{name:48s} {kind:16s} {tolerance:9.0e} {point.value:17.9f} {point.intervals:9d} "
                      f"{point.discretization_error:9.2e} {cpu:8.1f}")


if __name__ == "__main__":
    main()
