"""Fig. 7: effect of the shaft damping ratio zeta0 (a) and of the quadratic resistance delta0 (b)
on the frequency response near omega ~ 1, by multiple scales with the mean-speed condition (26).

Writes <out>/fig7_parameter_effects.png and .csv (columns: panel, value, curve, segment, sigma,
p_eff, mean_speed, twist_amplitude, stable). The work is
`enginedyn.figures.parameter_effects_figure` (also run by `enginedyn figures`).

    python scripts/fig7_parameter_effects.py [--config configs/fig4_two_dof_eps005.yaml] [--out DIR]
"""

import argparse
import os
from pathlib import Path

from enginedyn.data import bundled_config
from enginedyn.figures import parameter_effects_figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(bundled_config("fig4_two_dof_eps005")))
    parser.add_argument("--out", default="results/fig7", help="output directory")
    args = parser.parse_args()
    result = parameter_effects_figure(Path(args.out), args.config)
    print(result.report())


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    main()
