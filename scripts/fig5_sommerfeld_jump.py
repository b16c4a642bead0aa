"""The Sommerfeld jump on the soft coupling: p_eff ramped through the folds (`fig5_soft_coupling`).

The single cylinder on its soft coupling (zeta0 = 0.07: one S-shaped branch, folds at 5.55 and
5.86 bar) is marched while p_eff rises slowly from 5.2 to 6.2 bar along the lower branch and then
falls back from where it ended: the mean speed follows the stable branch, jumps up past the upper
fold and down past the lower one, and the two ramps draw the hysteresis loop over the branch of
steady states (`enginedyn sweep`). The work is `enginedyn.figures.sommerfeld_figure` (also run by
`enginedyn figures`).

    python scripts/fig5_sommerfeld_jump.py [--out DIR] [--fast]
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig5_soft_coupling"], __doc__.splitlines()[0])
