"""Fig. 9 counterpart: mean speed vs p_eff for several values of one parameter, with its sensitivity.

Panels (the paper's Fig. 9 gives no values; these are chosen around the bundled configs):
(a) external damping c (rigid), (b) rolling resistance (rigid), (c) aerodynamic drag
coefficient (rigid), (d) crankshaft output stiffness k0 (flexible). Every branch comes from
`enginedyn.continuation` in p_eff from 1.5 to 10 bar (the stiffest load needs 1.11 bar to turn at all); at every point the derivative of the mean
speed with respect to the panel's parameter comes from `enginedyn.sensitivity` (AD through the
collocation solution), drawn as an elasticity in the lower row.

    python scripts/fig9_parameter_study.py [--out DIR] [--fast] [--only a,b,c,d]

Writes fig9_parameter_study.png and one CSV per branch (points with d_mean_speed/d_KEY columns).
"""

import argparse
from pathlib import Path


import enginedyn

ROOT = Path(__file__).resolve().parents[1]
P_EFF = "operating_point.mean_effective_pressure"
PANELS = {
    "a": ("four_cylinder_rigid", "load.damping", [0.02, 0.1, 0.2], "c [N m s/rad]"),
    "b": ("four_cylinder_rigid", "load.vehicle.rolling_resistance", [0.008, 0.013, 0.02], "rolling resistance"),
    "c": ("four_cylinder_rigid", "load.vehicle.drag_coefficient", [0.25, 0.32, 0.45], "drag coefficient"),
    "d": ("four_cylinder_flexible", "crankshaft.output_stiffness", [0.1e6, 0.3e6, 0.6e6], "k0 [N m/rad]"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/fig9", help="output directory")
    parser.add_argument("--fast", action="store_true", help="coarse mesh (32 intervals), at most 60 points per branch")
    parser.add_argument("--only", default="a,b,c,d", help="comma-separated panels")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    panels = [p.strip() for p in args.only.split(",") if p.strip()]
    overrides = {"solver.intervals": 32} if args.fast else {}
    max_points = 60 if args.fast else 300

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(panels), figsize=(4.2 * len(panels), 6.5), squeeze=False, sharex=True)
    for col, panel in enumerate(panels):
        config_name, key, values, label = PANELS[panel]
        top, bottom = axes[0, col], axes[1, col]
        for i, value in enumerate(values):
            config = enginedyn.load_config(ROOT / "configs" / f"{config_name}.yaml", {key: value, **overrides})
            branch = enginedyn.continuation(config, P_EFF, 1.5e5, 10e5, max_points=max_points,
                                            sensitivity_outputs="mean_speed", sensitivity_params=[key])
            cols = branch.columns()
            branch.save(out / f"fig9{panel}_{i + 1}.json", out / f"fig9{panel}_{i + 1}.csv")
            p_bar, speed, stable = cols["value"] / 1e5, cols["mean_speed"], cols["stable"].astype(bool)
            for k in range(len(p_bar) - 1):
                style = "-" if stable[k] and stable[k + 1] else "--"
                top.plot(p_bar[k:k + 2], speed[k:k + 2], style, color=f"C{i}", lw=1.2,
                         label=f"{label} = {value:g}" if k == 0 else None)
            elasticity = value / speed * cols[f"d_mean_speed/d_{key}"]
            bottom.plot(p_bar, elasticity, color=f"C{i}", lw=1.2)
            print(f"({panel}) {key} = {value:g}: {len(p_bar)} points, {branch.end}, mean speed at "
                  f"{p_bar[-1]:.2f} bar {speed[-1]:.2f} rad/s, elasticity {elasticity[-1]:+.4f}; "
                  f"{len(branch.special_points)} special points, {branch.wall_time:.1f} s")
        top.set_title(f"({panel}) {key.split('.')[-1]}", fontsize=9)
        top.set_ylabel("mean speed [rad/s]")
        top.legend(fontsize=7)
        top.grid(alpha=0.3)
        bottom.set_xlabel("p_eff [bar]")
        bottom.set_ylabel(f"elasticity of mean speed\nw.r.t. {key.split('.')[-1]}", fontsize=8)
        bottom.grid(alpha=0.3)
    fig.suptitle("mean speed vs p_eff (solid stable, dashed unstable) and its sensitivity (AD)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "fig9_parameter_study.png", dpi=130, bbox_inches="tight")
    print(f"wrote {out / 'fig9_parameter_study.png'}")


if __name__ == "__main__":
    main()
