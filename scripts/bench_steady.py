"""Benchmark: periodic steady state by collocation vs marching CVODES from rest.

For each config it measures, in one run:
  build   - building the transcription and the IPOPT solver (first call, cold cache)
  solve   - one steady solve after the build (median of several; wall and CPU time, and how
            the solve went: condensed Newton steps, IPOPT iterations and IPOPT's time)
  march   - CVODES from rest until the mean speed of a 720 deg cycle is within 1e-6
            (relative) of the steady value and stays there (checked every 10 s simulated)
and prints the ratio march / solve; where the march never settled (or, for the stiff flexible
engine, is extrapolated from a shorter run) the ratio is printed as a lower bound and says so.

    python scripts/bench_steady.py [--quick] [--solve-only] [--profile CONFIG]

``--profile CONFIG`` instead profiles ten solves of one bundled config after two warm-up solves
(cProfile with CPU time) and prints the share of each part of the solve.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import enginedyn
from enginedyn.solvers import periodic

ROOT = Path(__file__).resolve().parents[1]
#: Simulated time [s] after which a march that has not settled is stopped.
LIMIT_S = 800.0


def time_steady(config, repeats: int):
    periodic.clear_caches()
    model = enginedyn.build_model(config)
    t0 = time.perf_counter()
    periodic.steady_solver(model)
    build = time.perf_counter() - t0
    times, cpu, orbit = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        orbit = enginedyn.steady_state(model)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return model, orbit, build, statistics.median(times), statistics.median(cpu)


def time_march(model, target: float, accuracy: float, chunk: float, limit: float, rtol: float):
    """Wall time of CVODES from rest until the last-cycle mean speed is within ``accuracy``.

    The state is marched in chunks of ``chunk`` seconds (one output each); after each chunk a
    short finely sampled run from the current state measures the mean speed of one cycle. The
    march counts as converged when two successive chunks are within ``accuracy`` of ``target``.
    """
    from enginedyn.solvers.simulate import initial_state

    x = initial_state(model)
    simulated, wall, hits = 0.0, 0.0, 0
    while simulated < limit:
        t0 = time.perf_counter()
        result = enginedyn.simulate(model, chunk, x0=x, dt=chunk, rtol=rtol, atol=rtol, progress=False)
        x = np.array([result.states[name][-1] for name in model.state_names])
        probe = enginedyn.simulate(model, 3 * 4 * np.pi / max(x[-1], 1.0), x0=x, dt=2e-5, rtol=rtol, atol=rtol, progress=False)
        wall += time.perf_counter() - t0
        simulated += chunk
        mean = probe.mean_speed
        hits = hits + 1 if mean is not None and abs(mean - target) / target < accuracy else 0
        if hits == 2:
            return wall, simulated
    return wall, float("nan")


def march_lower_bound(model, seconds_needed: float, rtol: float, sample: float = 10.0):
    """Lower bound of the march cost: wall time per simulated second (from rest, ``sample`` s at
    ``rtol``) times the simulated time the rigid engine needed (the same load and time constant)."""
    from enginedyn.solvers.simulate import initial_state

    t0 = time.perf_counter()
    enginedyn.simulate(model, sample, x0=initial_state(model), dt=1.0, rtol=rtol, atol=rtol, progress=False)
    return (time.perf_counter() - t0) / sample * seconds_needed


#: The parts of a steady solve the profile reports: (label, the functions whose cumulative time it is).
PARTS = (
    ("interval evaluations with Jacobians (CasADi)", ("collocation.py", "evaluate_system")),
    ("residual evaluations (CasADi)", ("collocation.py", "evaluate_residual")),
    ("inverses of the stage blocks", ("condensation.py", "stage_inverses")),
    ("transfer matrices by LU (the last Jacobian)", ("condensation.py", "steps")),
    ("condensed solves of the steps", ("condensation.py", "solve")),
    ("kink meshes", ("mesh.py", "mesh")),
    ("post-processing (outputs, extrema, time, multipliers)", ("periodic.py", "periodic_orbit")),
    ("self-check", ("periodic.py", "checked")),
)


def profile(name: str, solves: int = 10) -> None:
    """The share of each of :data:`PARTS` in the CPU time of ``solves`` cold steady solves."""
    import cProfile
    import pstats

    model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{name}.yaml"))
    for _ in range(2):
        enginedyn.steady_state(model)
    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    for _ in range(solves):
        enginedyn.steady_state(model)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = max(cumulative for (_, _, function), (_, _, _, cumulative, _) in stats.items()
                if function == "steady_state")
    print(f"{name}: {total / solves * 1e3:.1f} ms CPU per solve under the profiler")
    for label, (file, function) in PARTS:
        spent = sum(cumulative for (path, _, fn), (_, _, _, cumulative, _) in stats.items()
                    if fn == function and path.endswith(file))
        print(f"  {label:56s} {spent / total:6.1%}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (the march is always run)")
    parser.add_argument("--solve-only", action="store_true",
                        help="the build and the solve only, no march (on a shared machine: CPU times)")
    parser.add_argument("--rtol", type=float, default=1e-12,
                        help="CVODES tolerance of the march (1e-9 drifts by 3e-5 in mean speed over 300 s)")
    parser.add_argument("--profile", metavar="CONFIG", help="profile the solves of one bundled config instead")
    args = parser.parse_args()
    if args.profile:
        profile(args.profile)
        return
    repeats = 3 if args.quick else 10
    print(f"{'config':32s} {'build [s]':>10s} {'solve [ms]':>11s} {'march [s]':>10s} {'simulated [s]':>14s} {'ratio':>8s}")
    needed = None
    for name in ("four_cylinder_rigid", "four_cylinder_flexible", "single_cylinder_2dof"):
        config = enginedyn.load_config(ROOT / "configs" / f"{name}.yaml")
        model, orbit, build, solve, cpu = time_steady(config, repeats)
        print(f"{name:32s} solve CPU {cpu * 1e3:.1f} ms (wall {solve * 1e3:.1f} ms): {orbit.newton_steps} Newton steps, "
              f"{orbit.ipopt_iterations} IPOPT iterations in {orbit.ipopt_time * 1e3:.1f} ms", flush=True)
        if args.solve_only:
            continue
        if name == "four_cylinder_flexible":
            # marching the stiff shaft at rtol 1e-12 for minutes of simulated time exceeds any
            # reasonable budget: report a lower bound at a looser tolerance (which drifts more)
            march = march_lower_bound(model, needed, rtol=1e-10)
            print(f"{name:32s} {build:10.3f} {solve * 1e3:11.1f} {march:10.1f} {needed:14.0f} {march / solve:8.0f}x  (lower bound)")
            continue
        march, simulated = time_march(model, orbit.mean_speed, 1e-6, chunk=10.0, limit=LIMIT_S, rtol=args.rtol)
        if np.isnan(simulated):  # never settled: its cost so far is only a lower bound
            print(f"{name:32s} {build:10.3f} {solve * 1e3:11.1f} {march:10.1f} {'> ' + str(int(LIMIT_S)):>14s} "
                  f"{march / solve:8.0f}x  (lower bound: not within 1e-6 after {LIMIT_S:.0f} s simulated)")
            continue
        needed = needed or simulated
        print(f"{name:32s} {build:10.3f} {solve * 1e3:11.1f} {march:10.1f} {simulated:14.0f} {march / solve:8.0f}x")


if __name__ == "__main__":
    main()
