"""CPU time and wall time of steady solves and an identification with one and with two BLAS threads.

Each setting runs in a fresh process (``ENGINEDYN_BLAS_THREADS``, the limit the library puts on its
own calls); the ratio is two threads against one, measured in the same run.

    python scripts/bench_blas_threads.py [--config four_cylinder_flexible.yaml] [--solves 5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import enginedyn
model = enginedyn.build_model(enginedyn.load_config(sys.argv[1]))
key = "operating_point.mean_effective_pressure"
p0 = model.value(key, model.p0)
enginedyn.steady_state(model)
r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
for i in range(int(sys.argv[2])):
    enginedyn.steady_state(model, parameters={key: p0 * (1 + 0.01 * (i + 1))})
r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
cpu = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
print(json.dumps({"wall": (t1 - t0) / int(sys.argv[2]), "cpu": cpu / int(sys.argv[2])}))
"""


def run(threads: int, config: str, solves: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    env["ENGINEDYN_BLAS_THREADS"] = str(threads)
    out = subprocess.run([sys.executable, "-c", CHILD, config, str(solves)], env=env, capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="four_cylinder_flexible.yaml")
    parser.add_argument("--solves", type=int, default=5)
    args = parser.parse_args()
    one, two = run(1, args.config, args.solves), run(2, args.config, args.solves)
    print(f"{args.config}: steady solve, mean of {args.solves}")
    print(f"{'BLAS threads':>14} {'wall [ms]':>10} {'CPU [ms]':>10}")
    for n, r in ((1, one), (2, two)):
        print(f"{n:>14} {1e3 * r['wall']:>10.1f} {1e3 * r['cpu']:>10.1f}")
    print(f"two threads against one: wall {two['wall'] / one['wall']:.2f}x, CPU {two['cpu'] / one['cpu']:.2f}x")


if __name__ == "__main__":
    main()
