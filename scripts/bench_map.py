"""Engine-map throughput on this machine (docs/scale.md, docs/performance.md).

Three measurements on the rigid four-cylinder engine over p_eff x gear ratio:

1. Throughput [solves/s] of the same map on a Dask LocalCluster of 1 and of 2 workers (the
   workers warmed up first by a run of the same map: each has built its model and solvers; the
   fastest of three runs), and the speed-up of 2 over 1.
2. Overhead per task: the wall time of the 1-worker run less the time the worker spent in the
   chunks, per task, and per point as a fraction of a point's time on the worker; and the CPU
   time of this process (the client and the cluster's scheduler) per task.
3. The warm-started map (rows marched, serial, in-process) against cold solves of the same points:
   each point solved alone by ``steady_state`` from its cold start (same tolerance, the
   self-check) and its outputs taken as the map takes them; wall and CPU time per point, the
   largest difference of every output between the two, and where the map's CPU time goes (the
   process time of its parts per point, the fastest of three runs).
4. The machine's own ceiling for this work: the same chunks run without Dask by one process, and
   by two processes at once (started together at a barrier); the throughput of two over one is the
   speed-up that any scheduler could reach on these two cores at this moment.
5. What a LocalCluster of two idle workers and its scheduler take of a core (their CPU time over
   5 s without work).

Usage: ``python scripts/bench_map.py [--rows 8] [--points 12]``; prints one JSON document.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import time

import psutil

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

import enginedyn  # noqa: E402
from enginedyn.scale import engine_map as em  # noqa: E402
from enginedyn.scale.executor import Executor  # noqa: E402
from enginedyn.solvers import periodic, selfcheck  # noqa: E402

P_EFF = "operating_point.mean_effective_pressure"
GEAR = "load.vehicle.gear_ratio"


def _grid(rows: int, points: int, shift: float = 0.0) -> list[str]:
    return [f"{GEAR}={1.0 + shift}:{2.0 + shift}:{rows}", f"{P_EFF}=2 bar:8 bar:{points}"]


def _idle_share(seconds: float = 5.0) -> float:
    """CPU time of this process (client and scheduler) and its children (the workers) over
    ``seconds`` of waiting, per second: the share of a core they take without work."""
    processes = [psutil.Process(), *psutil.Process().children(recursive=True)]
    start = [sum(p.cpu_times()[:2]) for p in processes]
    time.sleep(seconds)
    return sum(sum(p.cpu_times()[:2]) - s for p, s in zip(processes, start)) / seconds


def _distributed(config, rows: int, points: int, workers: int, repeats: int = 3) -> dict:
    """The map on a LocalCluster of ``workers``: once to warm up (every worker builds its model and
    solvers), then ``repeats`` timed runs; the fastest is reported (the machine is shared), with
    the CPU time of this process (the client and the cluster's scheduler) per task in it; then
    the cluster's CPU share while idle."""
    text = em.config_text(config)
    axes = em.parse_grid(config, _grid(rows, points))
    chunks = em._chunks(text, list(axes), em.grid_points(axes), axes, list(em.DEFAULT_OUTPUTS), {}, "auto", 16)

    def fail(name, exc):
        raise exc

    best = None
    with Executor("local", workers, announce=lambda line: None) as executor:
        executor.run(em.run_chunk, chunks, lambda n, r: None, fail, progress=False)
        for _ in range(repeats):
            results = {}
            t0, c0 = time.perf_counter(), time.process_time()
            executor.run(em.run_chunk, chunks, results.__setitem__, fail, progress=False)
            wall, client = time.perf_counter() - t0, time.process_time() - c0
            if best is None or wall < best[0]:
                best = (wall, results, client)
        idle = _idle_share()
    wall, results, client = best
    solve = [row["solve_time_s"] for r in results.values() for row in r["rows"]]
    busy = sum(r["wall_time_s"] for r in results.values())
    n = sum(len(r["rows"]) for r in results.values())
    return {"workers": workers, "points": n, "tasks": len(chunks), "wall_s": wall, "solves_per_s": n / wall,
            "worker_busy_s": busy, "mean_solve_s": float(np.mean(solve)), "idle_cpu_share_of_a_core": idle,
            "client_cpu_per_task_s": client / len(chunks)}


#: The parts of a serial map whose CPU time is measured: (module, function) of each.
PARTS = {
    "newton": (em, "_warm_newton"),  # Newton's method from the warm start (IPOPT where it stops short)
    "self_checks": (selfcheck, "check_stack"),  # the self-checks of a row's states, together
    "extremes": (periodic, "stack_speed_and_twist_extremes"),
    "multipliers": (em, "_multipliers"),
    "balance_speeds": (em, "_balance_speed"),  # the energy-balance speed of every point (Eq. 19)
    "warm_starts": (em, "_guess"),
    "cold_solves": (em, "_cold_solve"),  # steady_state where Newton's method does not converge
}


def _breakdown(config, axes, repeats: int = 3) -> dict:
    """CPU time [ms] per point of the serial warm map in each of :data:`PARTS` (their process time
    summed over their calls; a part called within another counts in that one) and in all, the
    run of least total of ``repeats``."""
    spent: dict[str, float] = {}
    real = {name: getattr(module, attribute) for name, (module, attribute) in PARTS.items()}
    inside = []

    def timed(name):
        def part(*args, **kwargs):
            if inside:
                return real[name](*args, **kwargs)
            inside.append(name)
            c0 = time.process_time()
            try:
                return real[name](*args, **kwargs)
            finally:
                spent[name] = spent.get(name, 0.0) + time.process_time() - c0
                inside.pop()
        return part

    n = len(em.grid_points(axes))
    best = None
    try:
        for name, (module, attribute) in PARTS.items():
            setattr(module, attribute, timed(name))
        for _ in range(repeats):
            spent.clear()
            c0 = time.process_time()
            em.engine_map(config, dict(axes), scheduler="none", progress=False)
            total = time.process_time() - c0
            if best is None or total < best[0]:
                best = (total, dict(spent))
    finally:
        for name, (module, attribute) in PARTS.items():
            setattr(module, attribute, real[name])
    total, spent = best
    parts = {name: 1e3 * spent.get(name, 0.0) / n for name in PARTS}
    return {"total": 1e3 * total / n, **parts, "rest": 1e3 * total / n - sum(parts.values())}


def _plain_chunks(rows: int, points: int):
    config = enginedyn.load_config("four_cylinder_rigid.yaml")
    axes = em.parse_grid(config, _grid(rows, points))
    return em._chunks(em.config_text(config), list(axes), em.grid_points(axes), axes, list(em.DEFAULT_OUTPUTS), {},
                      "auto", 16)


def _plain_worker(rows: int, points: int, barrier, queue) -> None:
    """One process of the ceiling measurement: warm up on the chunks, wait for the others, time them."""
    chunks = _plain_chunks(rows, points)
    for _, payload in chunks:
        em.run_chunk(payload)
    barrier.wait()
    t0 = time.perf_counter()
    for _, payload in chunks:
        em.run_chunk(payload)
    queue.put(time.perf_counter() - t0)


def _ceiling(rows: int, points: int, processes: int, repeats: int = 3) -> float:
    """Throughput [solves/s] of ``processes`` plain processes each running every chunk at once
    (no Dask); the best of ``repeats``."""
    n = rows * points
    context = multiprocessing.get_context("spawn")
    best = 0.0
    for _ in range(repeats):
        barrier, queue = context.Barrier(processes), context.Queue()
        workers = [context.Process(target=_plain_worker, args=(rows, points, barrier, queue)) for _ in range(processes)]
        for worker in workers:
            worker.start()
        times = [queue.get() for _ in workers]
        for worker in workers:
            worker.join()
        best = max(best, processes * n / max(times))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=8)
    parser.add_argument("--points", type=int, default=12)
    args = parser.parse_args()
    config = enginedyn.load_config("four_cylinder_rigid.yaml")
    one = _distributed(config, args.rows, args.points, 1)
    two = _distributed(config, args.rows, args.points, 2)
    overhead_task = (one["wall_s"] - one["worker_busy_s"]) / one["tasks"]
    per_point = overhead_task * one["tasks"] / one["points"]

    model = enginedyn.build_model(config)
    enginedyn.steady_state(model)  # builds the solver
    axes = em.parse_grid(config, _grid(args.rows, args.points))
    points = em.grid_points(axes)
    em.engine_map(config, dict(axes), scheduler="none", progress=False)  # builds the Newton and branch solvers
    outputs = list(em.DEFAULT_OUTPUTS)
    t0, c0 = time.perf_counter(), time.process_time()
    warm = em.engine_map(config, dict(axes), scheduler="none", progress=False)
    t_warm, c_warm = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    cold = []
    for g, p in points:
        point = {GEAR: g, P_EFF: p}
        orbit, message = em._cold_solve(model, point)  # steady_state alone, from its cold start
        cold.append(em._outputs_of(model, orbit, outputs, point) if orbit is not None else {})
    t_cold, c_cold = time.perf_counter() - t0, time.process_time() - c0
    differences = {}
    for name in outputs:
        map_values = warm.table[name].to_numpy()
        cold_values = np.array([row.get(name, np.nan) for row in cold], dtype=float)
        if name == "stable":
            differences[name] = int(np.sum(map_values.astype(bool) != cold_values.astype(bool)))
        else:
            # margins near 0 absolute, the rest relative (the rigid engine's twist is 0)
            scale = 1.0 if name == "floquet_margin" else np.where(cold_values == 0, 1.0, np.abs(cold_values))
            differences[name] = float(np.max(np.abs(map_values.astype(float) - cold_values) / scale))
    breakdown = _breakdown(config, axes)
    plain_one = _ceiling(args.rows, args.points, 1)
    plain_two = _ceiling(args.rows, args.points, 2)
    speedup = two["solves_per_s"] / one["solves_per_s"]
    print(json.dumps({
        "grid": [args.rows, args.points], "cpu_count": os.cpu_count(),
        "one_worker": one, "two_workers": two, "speedup_2_over_1": speedup,
        "machine_ceiling": {"one_process_solves_per_s": plain_one, "two_processes_solves_per_s": plain_two,
                            "speedup_2_over_1": plain_two / plain_one},
        "dask_share_of_ceiling": speedup / (plain_two / plain_one),
        "overhead_per_task_s": overhead_task, "overhead_per_point_s": per_point,
        "overhead_per_point_vs_rigid_solve": per_point / one["mean_solve_s"],
        "warm_map_s": t_warm, "cold_solves_s": t_cold, "warm_speedup": t_cold / t_warm,
        "warm_map_cpu_ms_per_point": 1e3 * c_warm / len(points), "cold_cpu_ms_per_point": 1e3 * c_cold / len(points),
        "warm_speedup_cpu": c_cold / c_warm, "warm_map_cpu_breakdown_ms_per_point": breakdown,
        "warm_vs_cold_max_difference": differences,
    }, indent=2))


if __name__ == "__main__":
    main()
