"""Figs. 4 and 6: frequency response of the 2-DOF model near the primary resonance omega ~ 1.

Curves (paper's numbering): 1 multiple scales with (19), 2 the nonlinear model (a branch of
periodic steady states in p_eff by continuation), 3 the constant-coefficient model, 4 multiple
scales with (26). Writes <out>/<stem>.png (twist amplitude vs sigma; sigma vs p_eff) and
<out>/<stem>.csv (one row per point: curve, segment, sigma, p_eff, mean_speed, twist_amplitude, stable).

    python scripts/fig4_frequency_response.py --out results/fig4 --max-points 400
    python scripts/fig4_frequency_response.py --config configs/fig6_two_dof_eps024.yaml --out results/fig6 \
        --sigma -2.5 2.5 --p-range 0.7e5 30e5 --max-points 400
"""

import argparse
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.analysis.frequency_response import (constant_coefficient_curve, multiple_scales_curve,
                                                   nonlinear_curve)
from enginedyn.io.files import write_csv
from enginedyn.models.linearized import linearize
from enginedyn.plotting import plot_frequency_response

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "fig4_two_dof_eps005.yaml"))
    parser.add_argument("--out", default="results/fig4", help="output directory")
    parser.add_argument("--sigma", type=float, nargs=2, default=(-6.0, 6.0), metavar=("MIN", "MAX"))
    parser.add_argument("--p-range", type=float, nargs=2, default=(0.7e5, 4.0e5), metavar=("START", "STOP"),
                        help="p_eff range of the nonlinear branch [Pa]")
    parser.add_argument("--max-points", type=int, default=200, help="at most this many nonlinear branch points")
    args = parser.parse_args()
    out = Path(args.out)
    config = enginedyn.load_config(args.config)
    model = linearize(config)
    sigmas = np.linspace(args.sigma[0], args.sigma[1], 1201)
    branch = enginedyn.continuation(config, "operating_point.mean_effective_pressure", *args.p_range,
                                    max_points=args.max_points, ds_max=0.02, progress=False)
    curves = [multiple_scales_curve(model, sigmas, "19"), nonlinear_curve(model, branch),
              constant_coefficient_curve(model, sigmas), multiple_scales_curve(model, sigmas, "26")]
    stem = Path(args.config).stem
    plot_frequency_response(curves, out / f"{stem}.png", title=config.name, sigma_range=tuple(args.sigma))
    columns = {k: np.concatenate([c.columns()[k] for c in curves]) for k in curves[0].columns()}
    write_csv(out / f"{stem}.csv", columns)
    print(f"{config.name}: {model.dimensionless()}")
    for curve in curves:
        inside = (curve.sigma >= args.sigma[0]) & (curve.sigma <= args.sigma[1])
        k = int(np.argmax(np.where(inside, curve.twist_amplitude, -np.inf)))
        print(f"  {curve.label:32s} peak twist {curve.twist_amplitude[k]:.4f} rad at sigma {curve.sigma[k]:+.3f}, "
              f"p_eff {curve.p_eff[k] / 1e5:.4f} bar")
    print(f"wrote {out / (stem + '.png')} and {out / (stem + '.csv')}")


if __name__ == "__main__":
    main()
