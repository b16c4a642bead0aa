"""Fig. 12a-b: flexible engine (k0 = 0.1 MN m/rad, zeta0 = 0.005) at 8 bar, throw and flywheel speeds with misfire.

(a) healthy, (b) 50 % misfire of cylinders 1 and 3, (c, ours) the flywheel speed for one
cylinder's worth of misfire distributed three ways: the mean speed depends on the distribution.

    python scripts/fig12_misfire_flexible.py [--out DIR] [--fast]

Writes fig12.png and fig12.csv (speed of every throw and the flywheel for every case).
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig12"], __doc__.splitlines()[0])
