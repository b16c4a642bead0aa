"""Accuracy of the misfire identification against the Cramér–Rao bound, over seeded traces.

For each case (idle rigid, idle flexible, rigid in gear; 60-2 wheel, 0.05 deg tooth errors,
0.1 % noise, 4 cycles, levels 0.3 / 0.1 / 0.5 / 0.2) it fits N seeded synthetic traces and
their antithetic twins (tooth and noise draws negated) and prints, per level and for beta0:
the Cramér–Rao bound, the spread of the estimates, their ratio, the bias (antithetic pair
means) over the spread, and how often the 95 % interval holds the truth.

    python scripts/identify_accuracy.py [--traces N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers.identify import cramer_rao_bound, identify_misfire

ROOT = Path(__file__).resolve().parents[1]
TRUTH = (0.3, 0.1, 0.5, 0.2)


def accuracy(name: str, traces: int, noise: float = 1e-3, tooth_deg: float = 0.05, cycles: int = 4) -> dict:
    config = enginedyn.load_config(ROOT / "configs" / f"{name}.yaml")
    model = enginedyn.build_model(config.with_overrides({"operating_point.misfire": list(TRUTH)}))
    orbit = enginedyn.steady_state(model)
    beta0 = model.derived()["load_constant"]
    truth = np.append(TRUTH, beta0)
    estimates, pairs, covered = [], [], []
    previous = None
    for seed in range(traces):
        columns = synthetic_trace(orbit, cycles=cycles, noise_rel=noise, tooth_error_deg=tooth_deg, seed=seed)
        tooth, white = columns["draws"]
        twin = synthetic_trace(orbit, cycles=cycles, noise_rel=noise, tooth_error_deg=tooth_deg, draws=(-tooth, -white))
        results = []
        for c in (columns, twin):  # each fit started from the one before
            results.append(identify_misfire(config, validate_trace(c), tooth_error_deg=tooth_deg,
                                            guess=results[-1] if results else previous))
        previous = results[-1]
        values = [np.append(r.misfire, r.load_torque) for r in results]
        estimates.append(values[0])
        pairs.append(0.5 * (values[0] + values[1]))
        intervals = [*results[0].misfire_ci95, results[0].load_torque_ci95]
        covered.append([lo <= t <= hi for (lo, hi), t in zip(intervals, truth)])
    bound = np.sqrt(np.diag(cramer_rao_bound(config, validate_trace(columns), TRUTH, beta0,
                                             noise_std=noise * orbit.mean_speed, tooth_error_deg=tooth_deg)))
    spread = np.std(estimates, axis=0, ddof=1)
    return {"bound": bound, "spread": spread, "ratio": spread / bound,
            "bias": (np.mean(pairs, axis=0) - truth) / spread, "coverage": np.mean(covered, axis=0),
            "cyclic_irregularity": orbit.cyclic_irregularity}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--traces", type=int, default=50)
    args = parser.parse_args()
    labels = ["m1", "m2", "m3", "m4", "beta0"]
    for name in ("four_cylinder_rigid_idle", "four_cylinder_flexible_idle", "four_cylinder_rigid"):
        r = accuracy(name, args.traces)
        print(f"\n{name} (cyclic irregularity {r['cyclic_irregularity']:.2e}), {args.traces} traces + antithetic twins")
        print("| | " + " | ".join(labels) + " |")
        print("|---|" + "---:|" * len(labels))
        for key, fmt in (("bound", "{:.4g}"), ("spread", "{:.4g}"), ("ratio", "{:.3f}"), ("bias", "{:+.3f}"),
                         ("coverage", "{:.2f}")):
            print(f"| {key} | " + " | ".join(fmt.format(v) for v in r[key]) + " |")


if __name__ == "__main__":
    main()
