"""Benchmark: a fold curve of enginedyn against AUTO-07p's ISW = 2 fold continuation (docs/continuation.md).

The soft-coupling config (one cylinder, the coupling k0/ζ0 to the load: 2 DOF): the branch in
p_eff from 6 bar down, its fold (the first special point), continued in the output stiffness k0
from 500 to 1500 N m/rad, by both codes in one run:

- ours: ``enginedyn.continuation`` and ``enginedyn.continue_special_point`` on ``--intervals``
  (the mesh on the kinks);
- AUTO-07p (``scripts/auto07p_engine.py``, the flexible FUNC with N = 1, k0 = PAR(3) and
  c0 = 2 ζ0 sqrt(k0 I0)) for each ``--ntst``: IPS 7 from our orbit at 6 bar, NCOL 4, uniform
  mesh (IAD 0), ICP = [p_eff, T], ILP = 1, EPSS = 1e-7 (at 1e-10 it does not locate the LPs).
  Its branch has spurious LP pairs where the kinks cross its mesh points; the lowest LP is the
  fold. Then ISW = 2 from that LP, which AUTO runs in two stages: the first (5 points, free
  p_eff, T, the null vector's norm and its T component PAR(37)) only builds the null vector and
  ends at an EP label; the second restarts there with ICP = [1, 2, 3] (p_eff, T, whose null
  component AUTO adds, and k0), one run to each ``--checks`` k0 and to 1500, each ended there by
  UZSTOP (the cost per point: the run to 1500 and the first stage). ISW = 2 needs no derivatives
  from FUNC: with JAC = 0 AUTO differences FUNC for f_u and f_p and differences that again for
  the extended system's Jacobian, so its Newton stalls at EPSL = EPSU = 1e-10 and the fold runs
  use 1e-7 (and EPSS 1e-7: at 1e-10 the UZSTOP point is not located and the run goes past it).
  UZR points on the fold curve are not used: after one was located AUTO turned back along the
  curve. Ours likewise: a curve from 500 to each check value (it ends exactly there).

Printed: the model check (AUTO's mean speed at 5.9 bar against ours on its uniform mesh), the
points, CPU ms per point (AUTO: getrusage of its children, both ISW = 2 stages) and ours/AUTO,
and the fold's p_eff at k0 = 500 (each code's branch fold) and at each check value and 1500 from
each code against our curves on ``--reference`` intervals.

    python scripts/bench_auto_fold.py [--intervals 32] [--ntst 32,64,128] [--checks 750,1000,1250]
        [--reference 128] [--ds-max 0.1]

Exits 2 with a one-line message when bifpy is not installed.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_auto import ROOT, AutoCase, require_bifpy

KEY, KEY2 = "operating_point.mean_effective_pressure", "crankshaft.output_stiffness"
START, STOP = 6.0, 4.0  # branch [bar]
START2, STOP2 = 500.0, 1500.0  # k0 [N m/rad]
CHECK = 5.9  # p_eff [bar] of the model check on the upper strand
LP, UZ = 5, -4  # AUTO's type codes of a fold of a BVP and of a user point
CONFIG = ROOT / "configs" / "single_cylinder_soft_coupling.yaml"


def ours(intervals: int, checks: list[float], ds_max: float | None = None) -> tuple[dict, int, float]:
    """Our fold curves from k0 = 500 to each of ``checks`` [N m/rad] (``ds_max``: the largest step
    in scaled arclength, None the default): ({k0: p_eff [bar]} at 500 and at each check, points
    and CPU seconds of the curve to ``STOP2``)."""
    import enginedyn

    model = enginedyn.build_model(enginedyn.load_config(CONFIG, {"solver.intervals": intervals}))
    branch = enginedyn.continuation(model, KEY, START * 1e5, STOP * 1e5, progress=False)
    found, points, cpu = {}, 0, 0.0
    for stop2 in checks:
        c0 = time.process_time()
        curve = enginedyn.continue_special_point(model, branch, 1, KEY2, START2, stop2, progress=False, ds_max=ds_max)
        if stop2 == STOP2:
            points, cpu = len(curve.points), time.process_time() - c0
        found[START2] = curve.points[0]["value"] / 1e5
        found[stop2] = curve.points[-1]["value"] / 1e5
    return found, points, cpu


def auto(ae, ntst: int, dsmax: float, checks: list[float], workdir: Path) -> dict:
    """AUTO's branch and fold curves, from k0 = 500 to each of ``checks`` [N m/rad]. Returns the
    LPs of the branch [bar], the mean speed at ``CHECK`` [rad/s], {k0: p_eff [bar]} at the fold
    continued (the branch's lowest LP) and at each curve's end, the k0 each ends at, and the
    points and CPU seconds of both ISW = 2 stages of the curve to ``STOP2``."""
    import enginedyn

    model = enginedyn.build_model(enginedyn.load_config(CONFIG))
    case = AutoCase(ae, model, workdir, p_start=START)
    case.write_start(ntst)
    text = ae.constants(case.ndim, ntst, (STOP - 0.5, START + 0.5), [CHECK], ds=-0.1, dsmax=5.0, epss=1e-7, nmx=1000)
    branch = ae.run(case.exe, text, workdir)
    lps = [s for s in ae.solutions(workdir / "fort.8") if s.type == LP]
    lp = min(lps, key=lambda s: s.par[0])
    found = {START2: lp.par[0]}
    shutil.copy(workdir / "fort.8", workdir / "fort.3")

    def fold_run(label: int, stop2: float):
        text = ae.constants(case.ndim, ntst, (1.0, 15.0), [], ds=5.0, dsmax=dsmax, nmx=1000, eps=1e-7, epss=1e-7,
                            icp=(1, 2, 3), isw=2, irs=label, npar=36)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = ae.run(case.exe, text + f"UZSTOP = {{3: {stop2!r}}}\n", workdir)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return done.points, cpu, ae.solutions(workdir / "fort.8")[-1]

    points, cpu, null = fold_run(lp.label, STOP2)  # stage 1: the null vector, ends at an EP label
    shutil.copy(workdir / "fort.8", workdir / "fort.3")
    result = {"lps": sorted(s.par[0] for s in lps), "folds": found, "ends": {}}
    for stop2 in checks:  # stage 2: the curve from there
        n, c, last = fold_run(null.label, stop2)
        found[stop2] = last.par[0]
        result["ends"][stop2] = float(last.par[2])
        if stop2 == STOP2:
            result["points"], result["cpu"] = points + n, cpu + c
    result["speed"] = next(w for p, w, t in zip(branch.p_eff, branch.mean_speed, branch.types) if t == UZ)  # upper
    return result


def reference_speed(intervals: int) -> float:
    """Our mean speed at ``CHECK`` on ``intervals`` on the kinks [rad/s]."""
    import enginedyn

    model = enginedyn.build_model(enginedyn.load_config(CONFIG, {"solver.intervals": intervals}))
    return enginedyn.steady_state(model, parameters={KEY: CHECK * 1e5}).mean_speed


def uniform_speed(intervals: int) -> float:
    """Our mean speed at ``CHECK`` on a uniform mesh of ``intervals`` (AUTO's, kinks not followed) [rad/s]."""
    import enginedyn

    model = enginedyn.build_model(enginedyn.load_config(CONFIG, {"solver.intervals": intervals}))
    return enginedyn.steady_state(model, parameters={KEY: CHECK * 1e5}, follow_kinks=False,
                                  on_failure="ignore").mean_speed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=32, help="our solver.intervals")
    parser.add_argument("--ntst", default="32,64,128", help="AUTO's NTST, comma-separated")
    parser.add_argument("--dsmax", type=float, default=40.0, help="AUTO's DSMAX of the fold runs")
    parser.add_argument("--ds-max", type=float, default=None, help="our curve's largest step (default 0.1)")
    parser.add_argument("--checks", default="750,1000,1250", help="k0 [N m/rad] of the accuracy comparison "
                        "(each a curve from 500 to it; 1500 always)")
    parser.add_argument("--reference", type=int, default=128, help="intervals of the reference fold curve")
    args = parser.parse_args()
    ae = require_bifpy()
    if not all(v.isdigit() and int(v) > 0 for v in args.ntst.split(",")):
        parser.error(f"--ntst {args.ntst!r}: positive integers, comma-separated")
    ntsts = [int(v) for v in args.ntst.split(",")]
    try:
        checks = sorted({float(v) for v in args.checks.split(",")} | {STOP2})
    except ValueError:
        parser.error(f"--checks {args.checks!r}: numbers, comma-separated")
    if not all(START2 < v <= STOP2 for v in checks):
        parser.error(f"--checks {args.checks!r}: values in ({START2:g}, {STOP2:g}]")
    with tempfile.TemporaryDirectory(prefix="bench_auto_fold_") as tmp:
        runs = {n: auto(ae, n, args.dsmax, checks, ae.fresh_workdir(Path(tmp), str(n))) for n in ntsts}
    mine, my_points, my_cpu = ours(args.intervals, checks, args.ds_max)
    reference, _, _ = ours(args.reference, checks)
    fine = reference_speed(args.reference)
    mine_ms = 1e3 * my_cpu / my_points
    for n, theirs in runs.items():
        uniform = uniform_speed(n)
        print(f"NTST {n}: model check at {CHECK:g} bar: AUTO's mean speed {theirs['speed']:.10f} rad/s, ours on the "
              f"same uniform mesh {uniform:.10f} ({abs(theirs['speed'] / uniform - 1):.1e} apart; that mesh's error "
              f"{abs(uniform / fine - 1):.1e}); LPs of AUTO's branch [bar]: "
              f"{', '.join(f'{p:.7f}' for p in theirs['lps'])} (the lowest continued); curves end at k0 = "
              + ", ".join(f"{v:.6f}" for v in theirs["ends"].values()))
    print(f"{'code':24s} {'points':>6s} {'CPU [s]':>8s} {'CPU ms/pt':>10s} {'ours/AUTO':>9s}")
    print(f"{'ours, ' + str(args.intervals) + ' intervals':24s} {my_points:6d} {my_cpu:8.2f} {mine_ms:10.1f}")
    for n, theirs in runs.items():
        auto_ms = 1e3 * theirs["cpu"] / theirs["points"]
        print(f"{'AUTO ISW=2, NTST ' + str(n):24s} {theirs['points']:6d} {theirs['cpu']:8.2f} {auto_ms:10.1f} "
              f"{mine_ms / auto_ms:9.2f}")
    print(f"fold p_eff [bar] (relative error vs our curve on {args.reference} intervals):")
    for k0 in [START2, *checks]:
        ref = reference[k0]
        cells = [f"ours {mine[k0]:.7f} ({abs(mine[k0] / ref - 1):.1e})"]
        cells += [f"AUTO {n} {t['folds'][k0]:.7f} ({abs(t['folds'][k0] / ref - 1):.1e})" for n, t in runs.items()]
        print(f"  k0 = {k0:g}: reference {ref:.7f}; " + "; ".join(cells))


if __name__ == "__main__":
    main()
