"""Fig. 10a-b: max twist |theta_4 - psi| vs p_eff for k0 = 0.6 MN m/rad and two shaft damping ratios zeta0.

Branches by continuation (stable solid, unstable dashed) of
configs/four_cylinder_flexible_k06_zeta0_*.yaml.

    python scripts/fig10_twist_damping.py [--out DIR] [--fast]

Writes fig10.png, fig10a.csv and fig10b.csv (the branch points).
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig10"], __doc__.splitlines()[0])
