"""Fig. 9 counterpart: mean speed vs p_eff for several values of one parameter, with its sensitivity.

Panels (the paper's Fig. 9 gives no values; these are chosen around the bundled configs):
(a) external damping c (rigid), (b) rolling resistance (rigid), (c) aerodynamic drag
coefficient (rigid), (d) crankshaft output stiffness k0 (flexible), (e, ours) the same with the
shaft damped as a real crankshaft's (configs/four_cylinder_flexible_damped.yaml). Every branch comes from
`enginedyn.continuation` in p_eff from 1.5 to 10 bar (the stiffest load needs 1.11 bar to turn at all); at every point the derivative of the mean
speed with respect to the panel's parameter comes from `enginedyn.sensitivity` (AD through the
collocation solution), drawn as an elasticity in the lower row. The work is
`enginedyn.figures.parameter_study_figure` (also run by `enginedyn figures`).

    python scripts/fig9_parameter_study.py [--out DIR] [--fast] [--coarse] [--only a,b,c,d,e] [--replot]

Default: 64 mesh intervals and whole branches (as `enginedyn figures`; panels d and e take half an
hour or more each); --fast: at most 60 points per branch; --coarse: 32 intervals (three times faster, but
under-resolved for the stiff shaft at low p_eff); --replot: redraw the PNG from the branches stored
in DIR (fig9<panel>_<i>.json), solving nothing (seconds):

    python scripts/fig9_parameter_study.py --out docs/figures --replot

Writes fig9_parameter_study.png and one CSV per branch (points with d_mean_speed/d_KEY columns).
"""

import argparse
import os
import sys
from pathlib import Path

from enginedyn.errors import InputError

from enginedyn.figures import FIG9_MAX_POINTS, FIG9_PANELS, parameter_study_figure, replot_parameter_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/fig9", help="output directory")
    parser.add_argument("--fast", action="store_true", help="at most 60 points per branch")
    parser.add_argument("--coarse", action="store_true", help="32 mesh intervals instead of 64")
    parser.add_argument("--only", default=",".join(FIG9_PANELS), help="comma-separated panels")
    parser.add_argument("--replot", action="store_true", help="redraw from the branches stored in --out")
    args = parser.parse_args()
    panels = [p.strip() for p in args.only.split(",") if p.strip()]
    try:
        if args.replot:
            result = replot_parameter_study(Path(args.out), panels)
        else:
            result = parameter_study_figure(Path(args.out), panels, fast=args.coarse,
                                            max_points=60 if args.fast else FIG9_MAX_POINTS)
    except InputError as exc:  # an unknown panel, no stored branch: one line, exit 2
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    for key, value in result.numbers.items():
        print(f"{key} = {value:.6g}")
    print(f"wrote {result.files[0]}")


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    main()
