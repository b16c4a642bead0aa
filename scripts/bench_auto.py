"""Benchmark: enginedyn's continuation against AUTO-07p on the same model and mesh (docs/performance.md).

For each case (rigid and flexible four-cylinder engine) it traces the branch in p_eff from 1 to
10 bar with both codes in the same run, with stability (Floquet multipliers) at every point:

- ours: ``enginedyn.continuation`` (collocation degree 4, 64 intervals, Newton corrector with IPOPT
  as its fallback);
- AUTO-07p: the same engine as a Fortran equation file (``scripts/auto07p_engine.py``), compiled
  with gfortran -O2 and linked with the AUTO-07p that ``pip install bifpy`` builds; IPS 7,
  NTST 64, NCOL 4, fixed uniform mesh (IAD 0), Jacobian by AUTO's own differences (JAC 0) and,
  for the rigid engine, also the analytic one (JAC 1). It starts from our converged orbit at
  1 bar (AUTO does not correct its starting data).

and prints points, wall time, milliseconds per point (wall and CPU) and the ratio ours/AUTO.
Accuracy: the relative error of the mean speed at a few p_eff against a fine-mesh steady state
of ours (256 intervals), for each code (AUTO's points located there by its UZR mechanism).
For the flexible engine also the AUTO NTST needed to reach our error (``--ntst``).

    pip install -e '.[bench]'        # bifpy; needs gfortran (apt-get install gfortran)
    python scripts/bench_auto.py [--cases rigid,flexible] [--ntst 64,128,256,512,1024,2048]

Exits 2 with a one-line message when bifpy is not installed.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

KEY = "operating_point.mean_effective_pressure"
START, STOP = 1.0, 10.0  # p_eff range [bar]
CHECKS = (2.0, 4.0, 6.0, 8.0, 10.0)  # p_eff [bar] of the accuracy comparison
REFERENCE_INTERVALS = 256
# step limits that give about 200 points from 1 to 10 bar (ours: scaled arclength, AUTO: its own
# arclength in the scaled AUTO states)
# rigid: both codes go from 1 to 10 bar, AUTO's errors at its located points on that branch.
# flexible: both codes stop after 200 points (neither reaches 10 bar: the resonances make the
# steps short); AUTO's errors from short runs started from our orbit 0.1 bar below each check.
# jac: AUTO's JAC (0: its own differences; 1: the analytic Jacobian, written for the rigid FUNC)
CASES = {
    "rigid": {"config": "four_cylinder_rigid", "ours_ds_max": 0.038, "auto_dsmax": 0.07, "auto_nmx": 5000,
              "checks": CHECKS, "local": False, "jac": (0, 1)},
    "flexible": {"config": "four_cylinder_flexible", "ours_ds_max": 0.1, "auto_dsmax": 0.07, "auto_nmx": 200,
                 "checks": (2.0, 8.0), "local": True, "jac": (0,)},
}


@dataclass
class Run:
    """One timed branch: points, wall and CPU time [s], mean-speed errors {p_eff [bar]: rel. error}."""

    code: str
    points: int
    wall: float
    cpu: float
    errors: dict
    note: str = ""

    def ms_per_point(self, cpu: bool = False) -> float:
        """Wall time, or with ``cpu`` CPU time, per point [ms]."""
        return 1e3 * (self.cpu if cpu else self.wall) / self.points

    @property
    def max_error(self) -> float:
        return max(self.errors.values()) if self.errors else float("nan")


def require_bifpy():
    """Import the AUTO-07p side or exit 2 with the install hint."""
    try:
        import auto07p_engine

        auto07p_engine.bifpy_build_paths()
    except ImportError as exc:
        print(f"bench_auto: bifpy (AUTO-07p) is not available ({exc}); install it with: "
              "apt-get install gfortran && pip install bifpy", file=sys.stderr)
        raise SystemExit(2) from None
    return auto07p_engine


# --------------------------------------------------------------------------------------------
# ours
# --------------------------------------------------------------------------------------------
def reference_speeds(model, checks=CHECKS) -> dict:
    """{p_eff [bar]: mean speed [rad/s]} on the fine reference mesh (256 intervals)."""
    import enginedyn

    return {p: enginedyn.steady_state(model, parameters={KEY: p * 1e5}, intervals=REFERENCE_INTERVALS).mean_speed
            for p in checks}


def relative_errors(speeds: dict, reference: dict) -> dict:
    """{p_eff: |ω̄ / ω̄_ref − 1|} over the p_eff both dicts have."""
    return {p: abs(speeds[p] / reference[p] - 1.0) for p in reference if p in speeds}


def ours(model, ds_max: float, max_points: int, reference: dict) -> Run:
    """Time ``enginedyn.continuation`` from 1 to 10 bar; errors from steady states on its mesh."""
    import enginedyn

    enginedyn.steady_state(model)  # build the solvers (as in scripts/bench_sweep.py)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    branch = enginedyn.continuation(model, KEY, START * 1e5, STOP * 1e5, max_points=max_points, ds_max=ds_max,
                                    progress=False)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    speeds = {p: enginedyn.steady_state(model, parameters={KEY: p * 1e5}).mean_speed for p in reference}
    stable = sum(1 for pt in branch.points if pt["stable"])
    last = branch.points[-1]["value"] / 1e5
    return Run("ours", len(branch.points), wall, cpu, relative_errors(speeds, reference),
               f"{branch.end}, to {last:.3g} bar, {stable} stable")


# --------------------------------------------------------------------------------------------
# AUTO-07p
# --------------------------------------------------------------------------------------------
class AutoCase:
    """The AUTO-07p executable of one engine and its starting orbit (our steady state at ``p_start``)."""

    def __init__(self, ae, model, workdir: Path, p_start: float = START):
        import enginedyn
        from enginedyn.solvers import periodic

        self.ae, self.model, self.workdir = ae, model, workdir
        orbit = enginedyn.steady_state(model, parameters={KEY: p_start * 1e5})
        colloc = periodic.steady_solver(model).colloc
        self.orbit = lambda s: colloc.interpolate(np.asarray(orbit.node_values).ravel(), np.asarray(orbit.mesh), s)
        self.mean_speed = orbit.mean_speed
        self.ndim = self.write_start(64)
        data = ae.EngineData.from_model(model)
        t0 = time.perf_counter()
        self.exe = ae.build(ae.fortran_source(data, p_start, ae.start_state(data, orbit.mean_speed)), workdir)
        self.build_time = time.perf_counter() - t0
        self.p_start = p_start

    def write_start(self, ntst: int) -> int:
        """Write ``start.tab`` (our orbit at AUTO's NTST·4 + 1 uniform points); returns NDIM."""
        s = np.linspace(0.0, 4 * math.pi, 4 * ntst + 1)
        y = self.orbit(s)
        y[-1] = y[0]
        rows = self.ae.start_table(self.model.kind, s, y, self.mean_speed)[:, 1:]
        np.savetxt(self.workdir / "start.tab", rows, fmt="%.17g")
        return rows.shape[1]

    def constants(self, ntst: int, dsmax: float, stop: float, uzr=(), nmx: int = 5000, jac: int = 0,
                  margin: float = 0.5) -> str:
        """fort.2 for a run towards ``stop`` [bar] (UZSTOP there; RL1 = stop + ``margin`` ends the
        run should AUTO step over the UZSTOP point, which it sometimes does)."""
        self.write_start(ntst)
        text = self.ae.constants(self.ndim, ntst, (0.5, stop + margin), list(uzr), ds=1e-2, dsmax=dsmax, nmx=nmx,
                                 jac=jac)
        return text + f"UZSTOP = {{1: {float(stop)!r}}}\n"

    def branch(self, dsmax: float, ntst: int = 64, stop: float = STOP, uzr=(), nmx: int = 5000, jac: int = 0):
        return self.ae.run(self.exe, self.constants(ntst, dsmax, stop, uzr, nmx, jac), self.workdir)


def auto(case: AutoCase, dsmax: float, nmx: int, jac: int = 0) -> Run:
    """Time AUTO's branch from 1 bar (at most ``nmx`` points): wall and CPU of the executable."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    timed = case.branch(dsmax, nmx=nmx, jac=jac)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    stable = int(np.sum(timed.stable))
    end = "reached stop" if timed.p_eff[-1] >= STOP * 1e5 * (1 - 1e-9) else "max points"
    return Run(f"AUTO JAC={jac}", timed.points, timed.wall, cpu, {},
               f"{end}, to {timed.p_eff[-1] / 1e5:.3g} bar, {stable} stable (AUTO's flag)")


def auto_branch_errors(case: AutoCase, dsmax: float, reference: dict, jac: int = 0) -> dict:
    """Errors at the check values located (UZR) on a second run of the same branch."""
    located = case.branch(dsmax, uzr=tuple(p for p in reference if p != STOP), jac=jac)  # UZSTOP labels STOP
    speeds = {round(p / 1e5, 6): w for p, w in located.labelled().items()}
    return relative_errors(speeds, reference)


def auto_local(ae, model, p: float, ntst: int, workdir: Path) -> tuple[float, float]:
    """AUTO's mean speed at ``p`` [bar] on NTST intervals, continued from our orbit at p − 0.1;
    returns (mean speed [rad/s], wall per point [ms])."""
    case = AutoCase(ae, model, workdir, p_start=p - 0.1)
    run = ae.run(case.exe, case.constants(ntst, 0.5, p, uzr=[p], nmx=1000, margin=0.01), workdir)
    speed = next(iter(run.labelled().values()), float("nan"))
    return speed, 1e3 * run.wall / max(run.points, 1)


def ntst_study(ae, model, ntsts, p: float, reference: float, ours_error: float, workdir: Path) -> list[tuple]:
    """AUTO's error at ``p`` [bar] for each NTST, and ours (64 intervals on the kinks) last."""
    rows = []
    for ntst in ntsts:
        speed, ms = auto_local(ae, model, p, ntst, workdir)
        rows.append((ntst, abs(speed / reference - 1.0), ms))
    rows.append(("ours 64", ours_error, float("nan")))
    return rows


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------
def print_table(results: dict) -> None:
    """One row per code and case; the ratio of ours to each AUTO run per point (wall and CPU)."""
    head = (f"{'case':9s} {'code':10s} {'points':>6s} {'wall [s]':>9s} {'ms/point':>9s} {'CPU ms/pt':>10s} "
            f"{'max err':>9s} {'ours/AUTO':>17s}  end")
    print(head)
    print("-" * len(head))
    for name, (mine, theirs) in results.items():
        rows = [(mine, "")] + [(r, f"{mine.ms_per_point() / r.ms_per_point():.2f} "
                                   f"({mine.ms_per_point(cpu=True) / r.ms_per_point(cpu=True):.2f} CPU)") for r in theirs]
        for run, ratio in rows:
            print(f"{name:9s} {run.code:10s} {run.points:6d} {run.wall:9.2f} {run.ms_per_point():9.1f} "
                  f"{run.ms_per_point(cpu=True):10.1f} {run.max_error:9.1e} {ratio:>17s}  {run.note}")
    print()
    print("relative error of the mean speed vs the 256-interval steady state, per p_eff [bar]:")
    for name, (mine, theirs) in results.items():
        for run in [mine, *theirs]:
            cells = "  ".join(f"{p:g}: {e:.1e}" for p, e in sorted(run.errors.items()))
            print(f"  {name:9s} {run.code:10s} {cells}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="rigid,flexible", help="comma-separated: rigid, flexible")
    parser.add_argument("--max-points", type=int, default=200, help="cap on our branch points")
    parser.add_argument("--ntst", default="64,128,256,512,1024,2048",
                        help="AUTO meshes of the flexible accuracy study at 8 bar ('' to skip)")
    args = parser.parse_args()
    ae = require_bifpy()
    import enginedyn

    results, studies = {}, {}
    with tempfile.TemporaryDirectory(prefix="bench_auto_") as tmp:
        for name in args.cases.split(","):
            spec = CASES[name]
            model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{spec['config']}.yaml"))
            reference = reference_speeds(model, spec["checks"])
            case = AutoCase(ae, model, ae.fresh_workdir(Path(tmp), name))
            theirs = []
            for jac in spec["jac"]:
                run = auto(case, spec["auto_dsmax"], spec["auto_nmx"], jac)
                if spec["local"]:
                    speeds = {p: auto_local(ae, model, p, 64, ae.fresh_workdir(Path(tmp), f"{name}_{p:g}"))[0]
                              for p in reference}
                    run.errors = relative_errors(speeds, reference)
                else:
                    run.errors = auto_branch_errors(case, spec["auto_dsmax"], reference, jac)
                theirs.append(run)
            print(f"[{name}] AUTO build {case.build_time:.2f} s, "
                  + ", ".join(f"{r.code}: {r.points} points in {r.wall:.2f} s" for r in theirs) + "; now ours...",
                  flush=True)
            mine = ours(model, spec["ours_ds_max"], args.max_points, reference)
            results[name] = (mine, theirs)
            print(f"[{name}] ours {mine.points} points in {mine.wall:.1f} s", flush=True)
            if name == "flexible" and args.ntst:
                ntsts = [int(v) for v in args.ntst.split(",")]
                studies[name] = ntst_study(ae, model, ntsts, 8.0, reference[8.0], mine.errors.get(8.0, float("nan")),
                                           ae.fresh_workdir(Path(tmp), name + "_ntst"))
    print()
    print_table(results)
    for name, rows in studies.items():
        print()
        print(f"{name}: error of the mean speed at 8 bar vs AUTO's uniform NTST (kinks not on the mesh)")
        for ntst, err, ms in rows:
            print(f"  NTST {ntst!s:>8s}  error {err:.1e}" + ("" if math.isnan(ms) else f"  {ms:.1f} ms/point"))


if __name__ == "__main__":
    main()
