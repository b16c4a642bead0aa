"""Fig. 8a-d: rigid engine, exact vs constant inertia, loaded (vehicle, 8 bar) vs idle (no vehicle, 1 bar).

(a) mean speed vs p_eff by continuation for both inertias, energy-balance (Eq. 19) dots, the
minimum p_eff; (b) crank acceleration over a cycle, idle (thick) and loaded; (c), (d) speed over a
cycle with exact and constant inertia, loaded and idle.

    python scripts/fig8_inertia_and_load.py [--out DIR] [--fast]

Writes fig8a.png, fig8a_exact.csv, fig8a_constant.csv (the branches), fig8a_points.csv (steady
states and energy balance at the dots), fig8b.png/.csv, fig8c.png/.csv, fig8d.png/.csv.
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig8a", "fig8b", "fig8c", "fig8d"], __doc__.splitlines()[0])
