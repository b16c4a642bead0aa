"""Benchmark: all derivatives of three steady outputs w.r.t. every parameter, by AD vs one solve.

For each config it measures, in one run:
  solve    - one steady solve from the config (cold start, median of several, after the build)
  AD       - `enginedyn.sensitivity` given that orbit: the three default outputs w.r.t. all
             parameters (median, after the first call, which compiles the adjoint); solve and
             AD also as CPU time (a shared machine)
  first AD - the first call, compiling included
  FD       - the baseline: central finite differences, two steady solves per parameter
             warm-started from the orbit
and prints AD / solve and FD / AD.

    python scripts/bench_sensitivity.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import enginedyn

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, repeats: int) -> tuple[float, float]:
    """Median wall and CPU time of ``fn()`` [s]."""
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpu)


def finite_differences(model, orbit) -> float:
    t0 = time.perf_counter()
    p = model.parameters()
    for key in model.parameter_names:
        value = p[model.parameter_index(key)]
        h = 1e-3 * abs(value) if value else 1e-5
        for sign in (-1, 1):
            enginedyn.steady_state(model, parameters={key: value + sign * h}, guess=orbit)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rows = []
    for name in ("four_cylinder_rigid", "four_cylinder_flexible"):
        model = enginedyn.build_model(enginedyn.load_config(ROOT / "configs" / f"{name}.yaml"))
        orbit = enginedyn.steady_state(model)  # builds the solver
        solve, solve_cpu = median_time(lambda: enginedyn.steady_state(model), args.repeats)
        t0 = time.perf_counter()
        result = enginedyn.sensitivity(model, orbit=orbit)
        first = time.perf_counter() - t0
        ad, ad_cpu = median_time(lambda: enginedyn.sensitivity(model, orbit=orbit), args.repeats)
        fd = finite_differences(model, orbit)
        n_out, n_par = len(result.values), len(model.parameter_names)
        rows.append((name, n_out, n_par, solve, first, ad, fd))
        print(f"{name}: {n_out} outputs x {n_par} parameters: solve {1e3 * solve:.1f} ms, AD {1e3 * ad:.1f} ms "
              f"(first call {1e3 * first:.0f} ms), FD {fd:.2f} s; CPU: solve {1e3 * solve_cpu:.1f} ms, "
              f"AD {1e3 * ad_cpu:.1f} ms", flush=True)
    print()
    print("| config | outputs x params | one steady solve [ms] | AD [ms] | AD / solve | first AD call [ms] | FD [s] | FD / AD |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for name, n_out, n_par, solve, first, ad, fd in rows:
        print(f"| {name} | {n_out} x {n_par} | {1e3 * solve:.1f} | {1e3 * ad:.1f} | {ad / solve:.2f} | "
              f"{1e3 * first:.0f} | {fd:.2f} | {fd / ad:.0f}x |")


if __name__ == "__main__":
    main()
