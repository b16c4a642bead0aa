"""Fig. 7: effect of the shaft damping ratio zeta0 (a) and of the quadratic resistance delta0 (b)
on the frequency response near omega ~ 1, by multiple scales with the mean-speed condition (26).

Writes <out>/fig7_parameter_effects.png and .csv (columns: panel, value, curve, segment, sigma,
p_eff, mean_speed, twist_amplitude, stable).

    python scripts/fig7_parameter_effects.py [--config configs/fig4_two_dof_eps005.yaml] [--out DIR]
"""

import argparse
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.analysis.frequency_response import multiple_scales_curve
from enginedyn.io.files import write_csv
from enginedyn.models.linearized import linearize
from enginedyn.plotting import plot_response_families

ROOT = Path(__file__).resolve().parents[1]
ZETA0 = (0.03, 0.05, 0.10)
DELTA0 = (0.0, 2.0e-6, 5.0e-6)  # N m s^2: delta0 omega0^2 = 0, 2, 5 N m against 3 N m of the rest of the load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "fig4_two_dof_eps005.yaml"))
    parser.add_argument("--out", default="results/fig7", help="output directory")
    args = parser.parse_args()
    out = Path(args.out)
    config = enginedyn.load_config(args.config)
    sigmas = np.linspace(-4.0, 4.0, 1601)
    panels, columns = [], []
    for panel, (key, values, name) in enumerate([("crankshaft.output_damping_ratio", ZETA0, "zeta0"),
                                                 ("load.resisting_torque.quadratic", DELTA0, "delta0")]):
        family = []
        for value in values:
            curve = multiple_scales_curve(linearize(config.with_overrides({key: value})), sigmas, "26")
            family.append((f"{name} = {value:g}", curve))
            cols = curve.columns()
            columns.append({"panel": np.full(curve.sigma.size, float(panel)), "value": np.full(curve.sigma.size, value),
                            **cols})
            peak = curve.peak()
            print(f"{name} = {value:<8g} peak twist {peak['twist_amplitude']:.4f} rad at sigma {peak['sigma']:+.3f}, "
                  f"p_eff {peak['p_eff'] / 1e5:.3f} bar; unstable points: {int(np.sum(~curve.stable))}")
        panels.append((f"({'ab'[panel]}) effect of {name} (multiple scales, Eq. 26)", family))
    plot_response_families(panels, out / "fig7_parameter_effects.png", title=f"Fig. 7 on {config.name}")
    write_csv(out / "fig7_parameter_effects.csv", {k: np.concatenate([c[k] for c in columns]) for k in columns[0]})
    print(f"wrote {out / 'fig7_parameter_effects.png'} and {out / 'fig7_parameter_effects.csv'}")


if __name__ == "__main__":
    main()
