"""Steady states of random physical engines through the command line (docs/reliability.md).

    PYTHONPATH=. python scripts/reliability.py [--engines 48] [--seed 0] [--json F]

Each engine is drawn by :func:`random_engine` (1-8 cylinders, rigid or flexible, geometry,
masses, compression ratio, stiffnesses, damping, load and p_eff within the ranges of real
engines), written as a config and solved with ``enginedyn steady`` in this process. Prints the
rate of converged engines, the fallback routes used, the failures by cause and any run that
ended otherwise than with exit status 0 or 3, or with a non-finite number in its output.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import re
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


def run_steady(config: dict, fallback: bool = True) -> dict:
    """``enginedyn steady`` on one raw config, in this process (``--no-fallback`` unless
    ``fallback``): exit status, the JSON printed, the stderr line, the time, and whether the
    output holds a non-finite number."""
    from enginedyn.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "engine.yaml")
        path.write_text(yaml.safe_dump(config, sort_keys=False))
        out, err = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["steady", str(path), *([] if fallback else ["--no-fallback"])])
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
    return "other: " + line[:120]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--engines", type=int, default=48)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="F", help="also write every run's summary here")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    runs, t0 = [], time.perf_counter()
    for i in range(args.engines):
        config = random_engine(rng)
        run = run_steady(config)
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
