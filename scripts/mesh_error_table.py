"""The discretization-error estimate of steady states against the error measured on a fine mesh
(docs/steady_state.md), and the interval counts that error tolerances select.

    python scripts/mesh_error_table.py [--reference 512]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import enginedyn
from enginedyn.solvers.mesh_error import orbit_difference

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=int, default=512, help="intervals of the reference orbit")
    args = parser.parse_args()
    for name, meshes in (("four_cylinder_rigid", (8, 16, 32, 64)), ("four_cylinder_flexible", (32, 64))):
        model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{name}.yaml"))
        reference = enginedyn.steady_state(model, intervals=args.reference)
        print(f"{name} (reference: {args.reference} intervals)")
        print(f"{'intervals':>10s} {'estimate':>10s} {'error':>10s} {'ratio':>7s}")
        for n in meshes:
            orbit = enginedyn.steady_state(model, intervals=n, estimate_error=True)
            error = orbit_difference(orbit, reference)
            print(f"{n:10d} {orbit.discretization_error:10.2e} {error:10.2e} {orbit.discretization_error / error:7.3f}")
        if name == "four_cylinder_rigid":
            for tol in (1e-4, 1e-6, 1e-8):
                orbit = enginedyn.steady_state(model, error_tolerance=tol)
                print(f"  error_tolerance {tol:.0e}: {orbit.intervals} intervals, estimate "
                      f"{orbit.discretization_error:.2e}, error {orbit_difference(orbit, reference):.2e}")


if __name__ == "__main__":
    main()
