"""Mesh convergence of the steady-state mean speed (the table in docs/steady_state.md).

Relative error of the mean speed against a 512-interval, degree-6 reference, for degrees 3-5
and 16-256 intervals per 720 deg; for the flexible engine also with the mesh left on the
nominal dead centres (``follow_kinks=False``), to show why the mesh follows the kinks.

    python scripts/convergence_table.py
"""

from pathlib import Path

import enginedyn

ROOT = Path(__file__).resolve().parents[1]
INTERVALS = (16, 32, 64, 128, 256)


def table(name: str, follow_kinks: bool = True) -> None:
    model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{name}.yaml"))
    ref = enginedyn.steady_state(model, intervals=512, degree=6).mean_speed
    label = name + ("" if follow_kinks else " (mesh on nominal dead centres)")
    print(f"\n{label}: reference mean speed {ref:.12g} rad/s\n")
    print("| intervals | " + " | ".join(f"degree {d}" for d in (3, 4, 5)) + " |")
    print("|---:|" + "---:|" * 3)
    for k in INTERVALS:
        errors = []
        for d in (3, 4, 5):
            orbit = enginedyn.steady_state(model, intervals=k, degree=d, follow_kinks=follow_kinks, on_failure="ignore")
            errors.append(abs(orbit.mean_speed - ref) / ref if orbit.converged else float("nan"))
        print(f"| {k} | " + " | ".join(f"{e:.1e}" for e in errors) + " |")


if __name__ == "__main__":
    table("four_cylinder_rigid")
    table("four_cylinder_flexible")
    table("four_cylinder_flexible", follow_kinks=False)
    table("single_cylinder_2dof")
