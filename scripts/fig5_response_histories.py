"""Fig. 5a-b: response histories at one p_eff on the Fig. 4 system (Sommerfeld effect, paper Sec. 5.1).

At 1.4 bar (rho_hat = 0.395) multiple scales with (26) has three stable motions; from their
zero-order solutions (a) the nonlinear model, (b) Eq. (14) as printed at the speed of (26) and the
reduced linearized model with (26) (shaft mode and a speed equation) are marched. Every nonlinear
end state is polished into a periodic steady state and compared with the Fig. 4 branch. Then
`fig5_rho005` runs the nonlinear model at the paper's rho_hat = 0.05 on the Fig. 4 system with a
lighter load (configs/fig5_two_dof_eps005_light_load.yaml), from the three stable motions of its branch.

    python scripts/fig5_response_histories.py [--out DIR] [--fast]

Writes fig5.png, fig5.csv (twist windows), fig5_speeds.csv (load speeds) and fig5_motions.csv
(per motion: mean speed and twist amplitudes of the nonlinear, Eq. (14), reduced and multiple-scales
results), and fig5_rho005.png, fig5_rho005.csv (its twists).
"""

import os

from enginedyn.figures import script_main

if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")  # the figures go to files
    script_main(["fig5", "fig5_rho005"], __doc__.splitlines()[0])
