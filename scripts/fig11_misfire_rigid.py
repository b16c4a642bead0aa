"""Fig. 11a-b: rigid engine at 8 bar, speed over a cycle with misfire (paper Sec. 5.3).

(a) complete misfire of each cylinder in turn (the same signal up to a phase shift, the same mean
speed); (b) 50 % misfire of cylinders 1 and 3, of all four, and 25 % of all four.

    python scripts/fig11_misfire_rigid.py [--out DIR] [--fast]

Writes fig11.png and fig11.csv (speed of every case vs crank angle).
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig11"], __doc__.splitlines()[0])
