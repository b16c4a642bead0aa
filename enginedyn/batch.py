"""Misfire identification over a directory of traces: parallel (:mod:`enginedyn.scale.executor`),
resumable, with a CSV summary; steady (``identify_misfire``) or per cycle (``identify_cycles``).

Every trace's result is written atomically to ``OUT/<trace stem>.json`` as soon as it is done;
with ``resume`` the traces that already have one are not fitted again, so an interrupted batch
loses nothing but the traces in flight. ``OUT/summary.csv`` lists every trace (one row each,
bad traces and failed fits with their reason) and is rewritten at the end.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .blas import single_threaded
from .config import Config
from .errors import ConvergenceError, InputError, SolverError
from .sensors import DEFAULT_TOOTH_ERROR_DEG
from .io.files import batch_lock, write_text
from .results import Result

TRACE_SUFFIXES = (".csv", ".mf4")


@dataclass(frozen=True)
class BatchReport(Result):
    """Counts of a batch run and where its table is.

    Attributes
    ----------
    total
        Trace files in the directory.
    fitted
        Traces fitted in this run.
    skipped
        Traces whose result an earlier run left (``resume``).
    bad_input, failed
        Traces that could not be read, fits that did not converge.
    summary_csv
        ``OUT/summary.csv``: one row per trace.
    """

    total: int
    fitted: int
    skipped: int
    bad_input: int
    failed: int
    summary_csv: Path

    def summary(self) -> dict:
        """The counts and the table's path, as the command line prints them."""
        return {"traces": self.total, "fitted": self.fitted, "kept_from_earlier_run": self.skipped,
                "bad_input": self.bad_input, "failed": self.failed, "summary": str(self.summary_csv)}

    def to_pandas(self):
        """``summary_csv`` as a ``pandas.DataFrame``, one row per trace."""
        import pandas as pd

        return pd.read_csv(self.summary_csv)

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "BatchReport":
        return cls(total=data["traces"], fitted=data["fitted"], skipped=data["kept_from_earlier_run"],
                   bad_input=data["bad_input"], failed=data["failed"], summary_csv=Path(data["summary"]))


def find_traces(directory: str | Path, out: Path | None = None) -> list[Path]:
    """Trace files (CSV, MDF4) in ``directory``, sorted; the output directory's files excluded."""
    directory = Path(directory)
    files = sorted(p for p in directory.iterdir() if p.is_file() and p.suffix.lower() in TRACE_SUFFIXES)
    if out is not None:
        files = [p for p in files if p.resolve().parent != out.resolve()]
    if not files:
        raise InputError(f"{directory}: no trace files (*.csv, *.mf4)")
    return files


# worker state: the model of the current config (built once per process) and its last estimate
_WORKER: dict = {}


def _fit_one(trace_path: str, json_path: str) -> dict:
    """Fit one trace and write its JSON; returns its summary row (errors become rows too)."""
    from .io.traces import read_trace
    from .solvers.identify import identify_misfire
    from .solvers.transient_fit import identify_cycles

    row = {"trace": Path(trace_path).name}
    try:
        trace = read_trace(trace_path)
        if _WORKER["per_cycle"]:
            result = identify_cycles(_WORKER["model"], trace, fit=_WORKER["fit"], tooth_error_deg=_WORKER["tooth_error_deg"],
                                     load_model=_WORKER["load_model"])
        else:  # the worker's last fit starts the next (traces of one batch share their layout)
            result = identify_misfire(_WORKER["model"], trace, tooth_error_deg=_WORKER["tooth_error_deg"],
                                      guess=_WORKER.get("guess"), fit=_WORKER["fit"])
            _WORKER["guess"] = result
        status = "ok"
    except InputError as exc:
        return {**row, "status": "bad input", "message": str(exc)}
    except ConvergenceError as exc:
        if exc.result is None:
            return {**row, "status": "failed", "message": str(exc)}
        result, status = exc.result, "failed"
        result.warnings.insert(0, str(exc))
    except SolverError as exc:
        return {**row, "status": "failed", "message": str(exc)}
    result.save(json_path)
    return {**row, "status": status, "message": "; ".join(result.warnings), **_row_of(result.summary())}


def _fit_chunk(payload: dict) -> list[tuple[str, dict]]:
    """A group of traces on one worker (any backend): the model built once per worker and config,
    every trace fitted and its JSON written; ``(trace name, summary row)`` per trace."""
    from .scale.executor import worker_model

    if _WORKER.get("config") != payload["config"]:
        _WORKER.clear()
        _WORKER.update(model=worker_model(payload["config"]), config=payload["config"])
    _WORKER.update({k: payload[k] for k in ("tooth_error_deg", "per_cycle", "fit", "load_model")})
    return [(Path(trace).name, _fit_one(trace, json_path)) for trace, json_path in payload["traces"]]


def _row_of(summary: dict) -> dict:
    """The summary row of a result's JSON: the levels of a steady fit, or the cycles and the
    misfires found (``cycle:cylinder``) of a per-cycle fit, with a fitted load step's time [s] and
    torque after it [N m]; fitted keys as ``fitted_KEY``."""
    row = {"converged": summary["converged"]}
    if _per_cycle(summary):
        found = [f"{c['index']}:{j + 1}" for c in summary["cycles"] for j, flag in enumerate(c["misfired"]) if flag]
        row.update(cycles=len(summary["cycles"]), misfires=" ".join(found))
        if summary.get("load_model") == "step":
            step = summary.get("load_step") or {}
            row.update(load_step_time_s=step.get("time_s", {}).get("value"), load_step_torque=step.get("torque", {}).get("value"))
    else:
        for j, (m, (lo, hi)) in enumerate(zip(summary["misfire"], summary["misfire_ci95"]), start=1):
            row[f"misfire_{j}"], row[f"misfire_{j}_low"], row[f"misfire_{j}_high"] = m, lo, hi
    for key, entry in (summary.get("fitted") or {}).items():
        row[f"fitted_{key}"] = entry["value"]
    row.update(load_torque=summary["load_torque"], residual_rms=summary["residual_rms"],
               solve_time_s=summary["solve_time_s"])
    if "distinguishable" in summary:
        row["distinguishable"] = summary["distinguishable"]
    return row


def _per_cycle(summary: dict) -> bool:
    """Whether a result's JSON is that of a per-cycle fit (its ``cycles`` a list of cycles)."""
    return isinstance(summary.get("cycles"), list)


def _kind(summary: dict) -> tuple[bool, str | None]:
    """The kind of fit a result's JSON comes from: per cycle or not, and the per-cycle fit's load model."""
    per_cycle = _per_cycle(summary)
    return per_cycle, summary.get("load_model", "constant") if per_cycle else None


@single_threaded
def identify_batch(config: Config, directory: str | Path, *, out: str | Path | None = None, jobs: int = 1,
                   resume: bool = False, tooth_error_deg: float = DEFAULT_TOOTH_ERROR_DEG, progress: bool | None = None,
                   scheduler: str | None = None, per_cycle: bool = False, fit: Sequence[str] = (),
                   load_model: str = "constant") -> BatchReport:
    """Identify the misfire levels of every trace in ``directory``, on any execution backend.

    Parameters
    ----------
    config : Config
        The engine of every trace.
    directory : str or Path
        Directory of trace files (CSV, MDF4).
    out : str or Path, optional
        Result directory (default ``directory/identified``): one JSON per trace and ``summary.csv``.
    jobs : int
        Worker processes of a local cluster, at least 1.
    resume : bool
        Keep the results an interrupted run left in ``out``.
    tooth_error_deg : float
        Standard deviation of the crank wheel's edge positions [deg], 0 for an ideal encoder.
    progress : bool, optional
        Show a progress bar (default: only on a terminal).
    scheduler : str, optional
        ``"none"`` (this process), ``"local"`` (a Dask LocalCluster of ``jobs`` processes) or the
        address of a Dask scheduler (its workers must see ``directory`` and ``out``); default
        ``"none"`` for ``jobs = 1``, else ``"local"``. Traces go to the workers in groups.
    per_cycle : bool
        Fit every trace cycle by cycle (:func:`enginedyn.identify_cycles`) instead of as one
        steady state (:func:`enginedyn.identify_misfire`).
    fit : sequence of str
        Config keys estimated with the levels in every trace (``KEY`` or ``KEY=START``, as the
        ``fit`` of either function).
    load_model : str
        With ``per_cycle``: ``"constant"`` or ``"step"``, the load model of every trace's fit (a
        load step found, or not, per trace: :func:`enginedyn.identify_cycles`).

    Returns
    -------
    BatchReport
    """
    from .scale.executor import check_scheduler

    scheduler = check_scheduler(scheduler or ("none" if jobs == 1 else "local"), jobs)
    fit = [fit] if isinstance(fit, str) else list(fit)
    from .solvers.transient_fit import check_load_model

    check_load_model(load_model, per_cycle)
    if fit:  # a bad key is one error before the batch, not one per trace
        from .models import build_model
        from .solvers.fit_keys import fit_keys
        from .solvers.identify import reserved_keys

        model = build_model(config)
        fit_keys(model, fit, reserved=reserved_keys(model, model.p0))
    directory = Path(directory)
    out = Path(out) if out is not None else directory / "identified"
    traces = find_traces(directory, out)
    with batch_lock(out):
        return _identify_all(config, traces, out, jobs, resume, tooth_error_deg, progress, scheduler, per_cycle, fit,
                             load_model)


def _identify_all(config: Config, traces: list[Path], out: Path, jobs: int, resume: bool, tooth_error_deg: float,
                  progress: bool | None, scheduler: str, per_cycle: bool, fit: list[str], load_model: str) -> BatchReport:
    """The fits of :func:`identify_batch`, with the lock of ``out`` held."""
    from .scale.executor import Executor, config_text

    rows: dict[str, dict] = {}
    todo = []
    for path in traces:
        json_path = out / f"{path.stem}.json"
        if resume and json_path.exists():
            try:
                earlier = json.loads(json_path.read_text())
                if _kind(earlier) == (per_cycle, load_model if per_cycle else None):  # a result of another kind: fit again
                    rows[path.name] = {"trace": path.name, "status": "ok (earlier run)", **_row_of(earlier)}
                    continue
            except (ValueError, KeyError, TypeError):
                pass  # unreadable: fit again
        todo.append((path, json_path))
    skipped = len(rows)
    size = max(1, min(16, -(-len(todo) // (4 * jobs))))  # about four groups per worker
    text = config_text(config)
    chunks = [(f"traces_{k:05d}", {"config": text, "tooth_error_deg": tooth_error_deg, "per_cycle": per_cycle, "fit": fit,
                                   "load_model": load_model,
                                   "traces": [(str(p), str(j)) for p, j in todo[start:start + size]]})
              for k, start in enumerate(range(0, len(todo), size))]
    payloads = dict(chunks)

    def on_result(name: str, result: list) -> None:
        rows.update(result)

    def on_error(name: str, exc: BaseException) -> None:
        for trace, _ in payloads[name]["traces"]:
            rows[Path(trace).name] = {"trace": Path(trace).name, "status": "failed",
                                      "message": f"{exc.__class__.__name__}: {exc}"}

    try:
        with Executor(scheduler, jobs) as executor:
            executor.run(_fit_chunk, chunks, on_result, on_error, weights=[len(p["traces"]) for _, p in chunks],
                         progress=progress, desc="identify", unit="trace")
    finally:
        summary = _write_summary(out / "summary.csv", [rows[p.name] for p in traces if p.name in rows])
    statuses = [rows[p.name]["status"] for p in traces if p.name in rows]
    return BatchReport(total=len(traces), fitted=len(todo), skipped=skipped,
                       bad_input=statuses.count("bad input"), failed=statuses.count("failed"), summary_csv=summary)


def _write_summary(path: Path, rows: list[dict]) -> Path:
    names: list[str] = []
    for row in rows:
        names += [k for k in row if k not in names]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=names)
    writer.writeheader()
    writer.writerows(rows)
    return write_text(path, buffer.getvalue())
