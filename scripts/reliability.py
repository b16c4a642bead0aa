"""Steady states of random physical engines through the command line (docs/reliability.md).

    PYTHONPATH=. python scripts/reliability.py [--engines 48] [--seed 0] [--only 2,7] [--json F]
    PYTHONPATH=. python scripts/reliability.py --configs
    PYTHONPATH=. python scripts/reliability.py --branch [--max-points 1000]
    PYTHONPATH=. python scripts/reliability.py --check-cost

Each engine is drawn by :func:`random_engine` (1-8 cylinders, rigid or flexible, geometry,
masses, compression ratio, stiffnesses, damping, load and p_eff within the ranges of real
engines), written as a config and solved with ``enginedyn steady`` in this process. Prints the
rate of converged engines, the fallback routes used, the failures by cause and any run that
ended otherwise than with exit status 0 or 3, or with a non-finite number in its output.

``--configs``: the self-check of the steady state of every bundled config (with its fallback),
one line each. ``--branch``: the branch of the low-damping flexible engine from 5.5 to 20 bar
(``enginedyn sweep``) in two processes at once, with one and with two BLAS threads, compared
point by point; prints the largest differences. ``--check-cost``: the CPU time of the
self-check per branch point of 40-point sweeps of the rigid and the flexible four-cylinder.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

FIRING_ORDERS = {1: [1], 2: [1, 2], 3: [1, 3, 2], 4: [1, 3, 4, 2], 5: [1, 2, 4, 5, 3], 6: [1, 5, 3, 6, 2, 4],
                 7: [1, 3, 5, 7, 2, 4, 6], 8: [1, 8, 4, 3, 6, 5, 7, 2]}


def random_engine(rng: np.random.Generator, model: str | None = None, cylinders: int | None = None) -> dict:
    """A raw config of a random engine within the ranges of real ones (SI units)."""
    n = int(cylinders or rng.integers(1, 9))
    model = model or str(rng.choice(["rigid", "flexible"]))
    bore = rng.uniform(0.065, 0.14)
    crank_radius = bore * rng.uniform(0.8, 1.3) / 2
    rod = crank_radius * rng.uniform(3.0, 4.2)
    size = (bore / 0.08) ** 3
    piston, rod_mass = 0.4 * size * rng.uniform(0.7, 1.4), 0.5 * size * rng.uniform(0.7, 1.4)
    cg = rod * rng.uniform(0.25, 0.4)
    config = {
        "name": f"random {n}-cylinder {model}",
        "model": model,
        "engine": {
            "firing_order": FIRING_ORDERS[n], "bore": bore, "crank_radius": crank_radius, "rod_length": rod,
            "compression_ratio": rng.uniform(8.0, 20.0), "polytropic_index": rng.uniform(1.25, 1.35),
            "piston_mass": piston, "rod_mass": rod_mass, "rod_cg_from_crankpin": cg,
            "rod_inertia_cg": rod_mass * cg * (rod - cg) * rng.uniform(1.05, 1.3),
            "crank_inertia": 3e-3 * size * rng.uniform(0.6, 2.0), "valvetrain_inertia": 1e-3 * rng.uniform(0.5, 2.0),
            "cylinder_damping": rng.uniform(0.001, 0.01),
        },
        "load": {"flywheel_inertia": rng.uniform(0.05, 0.1 + 0.05 * n) * size, "damping": rng.uniform(0.005, 0.05)},
        "operating_point": {"mean_effective_pressure": rng.uniform(2e5, 20e5)},
    }
    if rng.random() < 0.5:
        config["load"]["vehicle"] = {
            "mass": rng.uniform(900, 2500), "wheel_radius": rng.uniform(0.28, 0.36),
            "gear_ratio": rng.uniform(0.7, 3.5), "final_drive": rng.uniform(3.0, 4.5),
            "rolling_resistance": rng.uniform(0.008, 0.015), "drag_coefficient": rng.uniform(0.25, 0.4),
            "frontal_area": rng.uniform(1.8, 2.6), "driveline_damping": rng.uniform(0.01, 0.1),
            "wheel_inertia": rng.uniform(2.0, 5.0)}
    else:
        config["load"]["resisting_torque"] = {"constant": n * rng.uniform(1.0, 8.0), "linear": rng.uniform(0.01, 0.1)}
    if model == "flexible":
        config["crankshaft"] = {"output_stiffness": rng.uniform(3e4, 5e5) * size,
                                "output_damping_ratio": rng.uniform(0.002, 0.05)}
        if n > 1:
            config["crankshaft"] |= {"throw_stiffness": rng.uniform(1e5, 1e6) * size,
                                     "throw_damping_ratio": rng.uniform(0.002, 0.05)}
    return config


NON_FINITE = re.compile(r"\b(NaN|-?Infinity)\b")


def run_steady(config: dict, fallback: bool = True, time_limit: float | None = None) -> dict:
    """``enginedyn steady`` on one raw config, in this process (``--no-fallback`` unless
    ``fallback``; ``--fallback-time-limit`` ``time_limit`` [s] if given): exit status, the JSON
    printed, the stderr line, the time, and whether the output holds a non-finite number."""
    from enginedyn.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "engine.yaml")
        path.write_text(yaml.safe_dump(config, sort_keys=False))
        out, err = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["steady", str(path), *([] if fallback else ["--no-fallback"]),
                         *([] if time_limit is None else ["--fallback-time-limit", str(time_limit)])])
        wall = time.perf_counter() - t0
    text = out.getvalue()
    return {"code": code, "result": json.loads(text) if text.strip() else {}, "stderr": err.getvalue().strip(),
            "time_s": wall, "non_finite": bool(NON_FINITE.search(text))}


def cause(run: dict) -> str:
    """The cause of a failed run, from its stderr line."""
    line = run["stderr"]
    if "no rotating steady state" in line or "no finite steady speed" in line:
        return "no steady state exists (the load exceeds the drive)"
    match = re.search(r"a march .*?from the best iterate (settles|diverges|stalls|stays aperiodic)", line)
    if match:
        return f"no route converged; the march {match.group(1)}"
    if "self-check failed" in line:
        return "self-check failed"
    if "the fallback stopped at its time limit" in line:
        return "the fallback reached its time limit"
    return "other: " + line[:120]


ROOT = Path(__file__).resolve().parents[1]
LOW_DAMPING = ROOT / "configs" / "four_cylinder_flexible_low_damping.yaml"


def bundled_checks() -> int:
    """The self-check of every bundled config's steady state, one line each; 1 if any fails."""
    from enginedyn import bundled_configs, load_config, steady_state

    failed = 0
    for name in bundled_configs():
        t0 = time.process_time()
        orbit = steady_state(load_config(name), on_failure="ignore")
        check = orbit.self_check
        failed += not check.get("passed", False)
        print(f"{name:<52} {orbit.route:<12.12} residual {check.get('residual', math.nan):8.2g}  closure "
              f"{check.get('energy_closure', math.nan):9.2g}  defect^2 {check.get('defect', math.nan) ** 2:8.2g}  "
              f"limit {check.get('energy_limit', math.nan):8.2g}  {'passed' if check.get('passed') else 'FAILED'}  "
              f"{time.process_time() - t0:5.1f} s CPU", flush=True)
    return 1 if failed else 0


def _sweep(threads: int, out: Path, max_points: int) -> subprocess.Popen:
    """``enginedyn sweep`` of the low-damping engine from 5.5 to 20 bar in a fresh process whose
    BLAS uses ``threads`` threads."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads),
               ENGINEDYN_BLAS_THREADS=str(threads))  # the library's own limit of its calls too
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    argv = [sys.executable, "-m", "enginedyn", "sweep", str(LOW_DAMPING), "--param",
            "operating_point.mean_effective_pressure", "--start", "5.5 bar", "--stop", "20 bar",
            "--max-points", str(max_points), "--json", str(out), "--no-progress"]
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def branch_comparison(max_points: int) -> int:
    """The 5.5-20 bar branch with one and with two BLAS threads, compared point by point; 1 if
    the runs differ in their number of points, stability or special points, or a value by more
    than 1e-8."""
    with tempfile.TemporaryDirectory() as tmp:
        outs = {n: Path(tmp, f"threads_{n}.json") for n in (1, 2)}
        t0 = time.perf_counter()
        runs = {n: _sweep(n, outs[n], max_points) for n in outs}
        for n, proc in runs.items():
            _, err = proc.communicate()
            if proc.returncode != 0:
                print(f"{n} thread(s): exit {proc.returncode}: {err.strip()}")
                return 1
        one, two = (json.loads(outs[n].read_text()) for n in (1, 2))
    wall = time.perf_counter() - t0
    print(f"5.5 -> 20 bar, {LOW_DAMPING.name}: {len(one['points'])} and {len(two['points'])} points, end "
          f"{one['end']!r} and {two['end']!r}, {wall:.0f} s for both at once (the sweeps' wall times "
          f"{one['wall_time_s']:.0f} and {two['wall_time_s']:.0f} s)")
    folds = [s["value"] / 1e5 for s in one["special_points"] if s["type"] == "fold"]
    print(f"folds [bar]: {', '.join(f'{v:.4f}' for v in folds)}")
    print("special points: " + ", ".join(f"{s['type']} {s['value'] / 1e5:.4f}" for s in one["special_points"]))
    same = len(one["points"]) == len(two["points"])
    worst = {}
    for key in ("value", "mean_speed", "twist_max", "max_multiplier"):
        worst[key] = max((abs(q[key] - p[key]) / abs(p[key]) for p, q in zip(one["points"], two["points"])), default=0.0)
    flips = sum(p["stable"] != q["stable"] for p, q in zip(one["points"], two["points"]))
    types = [s["type"] for s in one["special_points"]] == [s["type"] for s in two["special_points"]]
    special = max((abs(a["value"] - b["value"]) / a["value"] for a, b in zip(one["special_points"], two["special_points"])),
                  default=0.0)
    print("largest relative difference, point by point: " + ", ".join(f"{k} {v:.2g}" for k, v in worst.items())
          + f"; stability differs at {flips} points; special points {'the same types' if types else 'DIFFER'}, "
          f"values within {special:.2g}")
    return 0 if same and types and flips == 0 and max(worst.values()) <= 1e-8 and special <= 1e-8 else 1


def check_cost() -> int:
    """CPU time per branch point and of its self-check, over 40 points from 2 bar (after a short
    sweep that builds the solvers)."""
    from enginedyn import build_model, load_config
    from enginedyn.solvers import continuation as continuation_module
    from enginedyn.solvers import selfcheck

    spent: list[float] = []

    def timed(*args):
        t0 = time.process_time()
        check = selfcheck.check_orbit(*args)
        spent.append(time.process_time() - t0)
        return check

    continuation_module.check_orbit = timed
    key = "operating_point.mean_effective_pressure"
    for name in ("four_cylinder_rigid.yaml", "four_cylinder_flexible.yaml"):
        model = build_model(load_config(name))
        continuation_module.continuation(model, key, 2e5, 2.02e5, max_points=3, progress=False)
        spent.clear()
        t0 = time.process_time()
        branch = continuation_module.continuation(model, key, 2e5, 10e5, max_points=40, progress=False)
        total = time.process_time() - t0
        print(f"{name}: {len(branch.points)} points, {1e3 * total / len(branch.points):.0f} ms CPU per point, of "
              f"which the self-check {1e3 * sum(spent) / len(spent):.1f} ms ({100 * sum(spent) / total:.0f} %)")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--engines", type=int, default=48)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", metavar="I,J,...", default=None,
                        help="run only these of the engines drawn (numbered from 1 as printed)")
    parser.add_argument("--fallback-time-limit", type=float, default=None, metavar="S",
                        help="of every steady run (default: the config's, 60 s)")
    parser.add_argument("--json", metavar="F", help="also write every run's summary here")
    parser.add_argument("--configs", action="store_true", help="self-check the bundled configs instead")
    parser.add_argument("--branch", action="store_true",
                        help="compare the 5.5-20 bar low-damping branch with 1 and 2 BLAS threads instead")
    parser.add_argument("--max-points", type=int, default=1000, help="of --branch (default 1000)")
    parser.add_argument("--check-cost", action="store_true", help="time the self-check of branch points instead")
    args = parser.parse_args(argv)
    if args.check_cost:
        return check_cost()
    if args.configs:
        return bundled_checks()
    if args.branch:
        return branch_comparison(args.max_points)
    rng = np.random.default_rng(args.seed)
    runs, t0 = [], time.perf_counter()
    only = {int(i) for i in args.only.split(",")} if args.only else None
    for i in range(args.engines):
        config = random_engine(rng)
        if only is not None and i + 1 not in only:
            continue
        run = run_steady(config, time_limit=args.fallback_time_limit)
        run["engine"] = config["name"]
        run["p_eff_bar"] = config["operating_point"]["mean_effective_pressure"] / 1e5
        runs.append(run)
        route = run["result"].get("route", "")
        print(f"{i + 1:3d} {config['name']:<28} {run['p_eff_bar']:5.1f} bar  exit {run['code']}  "
              f"{run['time_s']:6.1f} s  {route or cause(run)}", flush=True)
    converged = [r for r in runs if r["code"] == 0]
    fallbacks = collections.Counter(r["result"]["route"] for r in converged
                                    if r["result"].get("route") not in ("cold start", "warm start"))
    failures = collections.Counter(cause(r) for r in runs if r["code"] == 3)
    bad = [r for r in runs if r["code"] not in (0, 3) or r["non_finite"]]
    print(f"\n{len(runs)} engines (seed {args.seed}), {time.perf_counter() - t0:.0f} s")
    print(f"converged: {len(converged)} ({100 * len(converged) / max(len(runs), 1):.0f} %), "
          f"by a fallback route: {sum(fallbacks.values())}")
    for route, count in fallbacks.most_common():
        print(f"  {count:3d}  {route}")
    print(f"not converged (exit 3): {sum(failures.values())}")
    for reason, count in failures.most_common():
        print(f"  {count:3d}  {reason}")
    print(f"other exit status or non-finite output: {len(bad)}")
    if args.json:
        Path(args.json).write_text(json.dumps([{k: r[k] for k in ("engine", "p_eff_bar", "code", "stderr", "time_s")}
                                               | {"route": r["result"].get("route")} for r in runs], indent=2))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
