"""Fig. 5 counterpart: the Sommerfeld jump in time.

At one p_eff (6 bar) the single cylinder on its soft coupling has two stable steady states,
below and above the torsional resonance (and an unstable one between). Transients from
different initial speeds land on one or the other; each end state, polished into a periodic
steady state, matches a branch point of `enginedyn sweep`.

    python scripts/fig5_sommerfeld_jump.py [--out DIR] [--duration S]
"""

import argparse
from pathlib import Path

import numpy as np

import enginedyn

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/fig5", help="output directory")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated time per run [s]")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = enginedyn.load_config(ROOT / "configs" / "single_cylinder_soft_coupling.yaml",
                                   {"operating_point.mean_effective_pressure": "6 bar"})
    model = enginedyn.build_model(config)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    rows = []
    for w0 in (300.0, 600.0, 750.0, 950.0):
        history = enginedyn.simulate(model, args.duration, initial_speed=w0, dt=2e-3)
        orbit = enginedyn.steady_state(model, guess=history)
        rows.append((w0, history.mean_speed, orbit.mean_speed, orbit.stable))
        ax.plot(history.t, history.outputs["speed"], lw=0.6, label=f"from {w0:.0f} rad/s")
        print(f"initial {w0:6.0f} rad/s -> transient {history.mean_speed:9.3f} rad/s -> steady state "
              f"{orbit.mean_speed:9.3f} rad/s ({'stable' if orbit.stable else 'unstable'})")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("load speed [rad/s]")
    ax.set_title("single cylinder, soft coupling, p_eff = 6 bar: Sommerfeld jump", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.savefig(out / "fig5_sommerfeld_jump.png", dpi=130, bbox_inches="tight")
    np.savetxt(out / "fig5_sommerfeld_jump.csv", np.array(rows, dtype=float), delimiter=",",
               header="initial_speed,transient_mean_speed,steady_mean_speed,stable", comments="")


if __name__ == "__main__":
    main()
