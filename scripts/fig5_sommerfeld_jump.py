"""The soft-coupling counterpart of Fig. 5a: the Sommerfeld jump in time (`fig5_soft_coupling`).

At one p_eff (6 bar) the single cylinder on its soft coupling has two stable steady states,
below and above the torsional resonance (and an unstable one between). Transients from
different initial speeds land on one or the other; each end state, polished into a periodic
steady state, matches a branch point of `enginedyn sweep`. The work is
`enginedyn.figures.sommerfeld_figure` (also run by `enginedyn figures`).

    python scripts/fig5_sommerfeld_jump.py [--out DIR] [--duration S]
"""

import argparse
import os
from pathlib import Path

from enginedyn.figures import sommerfeld_figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/fig5", help="output directory")
    parser.add_argument("--duration", type=float, default=240.0, help="simulated time per run [s]")
    args = parser.parse_args()
    result = sommerfeld_figure(Path(args.out), duration=args.duration)
    print(result.report(".6f", "rad/s"))


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    main()
