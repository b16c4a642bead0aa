"""Fig. 3: ideal-cycle cylinder pressure vs crank angle for p_eff = 5 and 10 bar (peaks 47.0 and 74.08 bar).

    python scripts/fig3_pressure.py [--out DIR] [--fast]

Writes fig3.png and fig3.csv (crank_angle_deg, pressure_bar_peff_10, pressure_bar_peff_5).
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig3"], __doc__.splitlines()[0])
