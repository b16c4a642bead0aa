"""The Sommerfeld region of the soft coupling in (p_eff, k0) and (p_eff, zeta0) (`sommerfeld_region`).

The single cylinder on its soft coupling (zeta0 = 0.07 where it is not varied: one S-shaped
branch in p_eff, folds at 5.55 and 5.86 bar) has two stable steady states and an unstable one
between the two fold curves. The folds of the branch are continued in the shaft stiffness k0 and
in the damping ratio zeta0 (`enginedyn sweep2`), the region between them shaded, the cusp where
they meet marked, and the folds of one-parameter sweeps in p_eff at 20 values of the second
parameter (brute force) drawn over them. The work is
`enginedyn.figures.sommerfeld_region_figure` (also run by `enginedyn figures`).

    python scripts/fig_sommerfeld_region.py [--out DIR] [--fast]
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["sommerfeld_region"], __doc__.splitlines()[0])
