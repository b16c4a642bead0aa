"""Figs. 4 and 6: frequency response of the 2-DOF model near the primary resonance omega ~ 1.

Curves (paper's numbering): 1 multiple scales with (19), 2 the nonlinear model (a branch of
periodic steady states in p_eff by continuation), 3 the constant-coefficient model, 4 multiple
scales with (26). Writes <out>/<stem>.png (twist amplitude vs sigma; sigma vs p_eff) and
<out>/<stem>.csv (one row per point: curve, segment, sigma, p_eff, mean_speed, twist_amplitude, stable).
The work is `enginedyn.figures.frequency_response_figure` (also run by `enginedyn figures`).

    python scripts/fig4_frequency_response.py --out results/fig4 --samples 2201 --max-points 800
    python scripts/fig4_frequency_response.py --config configs/fig6_two_dof_eps024.yaml --out results/fig6 \
        --sigma -2.5 2.5 --p-range 0.7e5 30e5 --max-points 400
"""

import argparse
import os
from pathlib import Path

from enginedyn.data import bundled_config
from enginedyn.figures import FIG4_P_RANGE, FIG4_SIGMA, frequency_response_figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(bundled_config("fig4_two_dof_eps005")))
    parser.add_argument("--out", default="results/fig4", help="output directory")
    parser.add_argument("--sigma", type=float, nargs=2, default=FIG4_SIGMA, metavar=("MIN", "MAX"))
    parser.add_argument("--samples", type=int, default=1201, help="detuning values of the multiple-scales curves")
    parser.add_argument("--p-range", type=float, nargs=2, default=FIG4_P_RANGE, metavar=("START", "STOP"),
                        help="p_eff range of the nonlinear branch [Pa]")
    parser.add_argument("--max-points", type=int, default=200, help="at most this many nonlinear branch points")
    args = parser.parse_args()
    result = frequency_response_figure(Path(args.out), args.config, sigma=tuple(args.sigma), p_range=tuple(args.p_range),
                                       max_points=args.max_points, samples=args.samples)
    for number in range(1, 5):
        print(f"  curve {number}: peak twist {result.numbers[f'curve{number}_peak_twist']:.4f} rad at sigma "
              f"{result.numbers[f'curve{number}_sigma_at_peak']:+.3f}, p_eff "
              f"{result.numbers[f'curve{number}_p_eff_at_peak_bar']:.4f} bar")
    print("wrote " + " and ".join(str(p) for p in result.files))


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    main()
