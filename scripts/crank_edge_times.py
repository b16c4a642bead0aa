"""Edge times of a wheel on throw 1 (``location: crank``) from the steady orbit, against CVODES.

For each config and mesh it solves the steady state, takes the edge times of throw 1 over one
cycle (``synthetic_trace(..., location="crank")``: Newton's method on theta_1 = psi + z_1 of the
collocation polynomials) and marches the engine in time from the orbit's state at psi = 0
(``simulate``, rtol = atol = 1e-12, theta_1 sampled every ``--dt``), the crossings of theta_1
found on the cubic Hermite interpolant. Prints the largest difference [s], over the period, and
the same for the flywheel's edge times against throw 1's (what the twist shifts).

    python scripts/crank_edge_times.py [--dt 1e-5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers.collocation import GaussLegendre, interpolate_nodes

ROOT = Path(__file__).resolve().parents[1]
CASES = (("four_cylinder_flexible_misfire_cylinder1", None, None), ("four_cylinder_flexible_misfire_cylinder1", 128, 5),
         ("four_cylinder_flexible_idle", None, None), ("four_cylinder_flexible_idle", 128, 5))


def crossings(t, angle, speed, targets):
    """Times at which the cubic Hermite interpolant of (t, angle, speed) passes ``targets`` (Newton)."""
    i = np.searchsorted(angle, targets) - 1
    h = t[i + 1] - t[i]
    ya, yb, da, db = angle[i], angle[i + 1], speed[i] * h, speed[i + 1] * h
    s = (targets - ya) / (yb - ya)
    for _ in range(30):
        s2, s3 = s * s, s * s * s
        f = (2 * s3 - 3 * s2 + 1) * ya + (s3 - 2 * s2 + s) * da + (-2 * s3 + 3 * s2) * yb + (s3 - s2) * db - targets
        df = (6 * s2 - 6 * s) * ya + (3 * s2 - 4 * s + 1) * da + (6 * s - 6 * s2) * yb + (3 * s2 - 2 * s) * db
        s = s - f / df
    return t[i] + s * h


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dt", type=float, default=1e-5, help="sample interval of the time march [s]")
    args = parser.parse_args()
    print(f"{'config':<42} {'mesh':>9} {'|z_1| max':>10} {'crank vs CVODES':>16} {'/ period':>9} {'flywheel shift':>15}")
    for name, intervals, degree in CASES:
        model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{name}.yaml"))
        orbit = enginedyn.steady_state(model, intervals=intervals, degree=degree)
        cols = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0, location="crank")
        flywheel = synthetic_trace(orbit, cycles=1, noise_rel=0.0, tooth_error_deg=0.0)
        n = model.cylinders
        nodes = np.asarray(orbit.node_values)
        y0 = interpolate_nodes(GaussLegendre(orbit.degree), nodes, orbit.mesh, np.zeros(1))[0]
        history = enginedyn.simulate(model, 1.05 * orbit.period, x0=np.concatenate([y0[:n], [0.0], y0[n:]]),
                                     dt=args.dt, rtol=1e-12, atol=1e-12, progress=False)
        march = crossings(history.t, history.states["theta_1"], history.states["omega_1"],
                          np.radians(cols["crank_angle_deg"]))
        march -= march[0]
        error = np.abs(cols["time_s"] - march).max()
        shift = np.abs(flywheel["time_s"] - cols["time_s"]).max()
        mesh = f"{orbit.intervals}x{orbit.degree}"
        print(f"{name:<42} {mesh:>9} {np.abs(nodes[:, :, 0]).max():>10.3g} {error:>14.3g} s {error / orbit.period:>9.2g} "
              f"{shift:>13.3g} s")


if __name__ == "__main__":
    main()
