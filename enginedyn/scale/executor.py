"""Execution backends of batch work: in-process, a local Dask cluster, or an existing Dask scheduler.

Work is a list of chunks (a row of an engine map, a group of traces). Each chunk is one Dask
task whose payload holds the config as JSON text, never a CasADi object: a worker builds the
model once per config text (:func:`worker_model`) and reuses it, with its compiled solvers, for
every chunk it runs. A chunk whose worker dies is run again on another one (``retries``); a chunk
that raises is reported to the caller, who records its items as failed. Results come back to the
calling process as they finish, in completion order, so the caller can write each at once.

Backends (``scheduler``):

``"none"``
    In this process, one chunk after another (no Dask).
``"local"``
    A :class:`distributed.LocalCluster` of ``jobs`` worker processes, one thread each, BLAS and
    OpenMP pinned to one thread; its dashboard address is announced when it starts.
``"tcp://host:port"`` (any other string)
    The address of a running Dask scheduler (e.g. of a dask-jobqueue or Kubernetes cluster).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import InputError

#: Environment variables that set the thread counts of BLAS and OpenMP: one per worker.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: Dask settings of a local cluster (its scheduler and its workers): no statistical profiler
#: sampling every thread's stack every 10 ms, and the event loops' tick, the system monitor and the
#: memory monitor every second instead of every 20, 500 and 100 ms. Each competes with the solves
#: for the GIL and the cores (an idle cluster's share of a core: scripts/bench_map.py, docs/scale.md).
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                       "distributed.admin.system-monitor.interval": "1s",
                       "distributed.worker.memory.monitor-interval": "1s"}
#: How often a chunk is run again after its worker died (Dask ``retries``).
DEFAULT_RETRIES = 3

# the models a worker process has built, keyed by the config's JSON text
_MODELS: dict[str, Any] = {}


def config_text(config) -> str:
    """The config as canonical JSON text: the payload of a chunk and the key of a worker's model.

    Parameters
    ----------
    config : Config
        The config sent to the workers.

    Returns
    -------
    str
        Its JSON, keys sorted.
    """
    return json.dumps(config.to_dict(), sort_keys=True)


def worker_model(text: str):
    """The model of the config ``text`` (:func:`config_text`), built once per process.

    Parameters
    ----------
    text : str
        The config as JSON text.

    Returns
    -------
    EngineModel
    """
    model = _MODELS.get(text)
    if model is None:
        from ..config import load_config
        from ..models import build_model

        if len(_MODELS) >= 8:  # a worker of a long-lived cluster serves many configs
            _MODELS.pop(next(iter(_MODELS)))
        model = _MODELS[text] = build_model(load_config(json.loads(text)))
    return model


def pin_threads() -> None:
    """Set one BLAS/OpenMP thread in this process's environment (libraries loaded later obey it)."""
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"


try:
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - distributed is a dependency; only "none" works without it
    _WorkerPlugin = object


class PinThreads(_WorkerPlugin):
    """Dask worker plugin: one BLAS/OpenMP thread in every worker (of an existing cluster too)."""

    name = "enginedyn-pin-threads"

    def setup(self, worker):  # noqa: D401 - Dask plugin API
        pin_threads()


def check_scheduler(scheduler: str, jobs: int) -> str:
    """Validate ``scheduler`` and ``jobs`` before any work starts.

    Parameters
    ----------
    scheduler : str
        ``"none"``, ``"local"`` or the address of a Dask scheduler.
    jobs : int
        Worker processes of a local cluster, at least 1.

    Returns
    -------
    str
        ``scheduler`` itself.
    """
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InputError(f"scheduler: expected 'none', 'local' or a Dask scheduler address, got {scheduler!r}")
    if not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"jobs: need at least 1, got {jobs}")
    return scheduler.strip()


class Executor:
    """Runs chunks of work on one of the backends; a context manager (the cluster lives inside).

    Parameters
    ----------
    scheduler : str
        ``"none"`` (in-process, serial), ``"local"`` (a LocalCluster of ``jobs`` processes) or the
        address of a running Dask scheduler.
    jobs : int
        Worker processes of a local cluster.
    retries : int
        Runs of a chunk after its worker died, before it counts as failed.
    announce : callable, optional
        Called with one line of text (the dashboard address); default: written to stderr.
    """

    def __init__(self, scheduler: str = "local", jobs: int = 1, *, retries: int = DEFAULT_RETRIES,
                 announce: Callable[[str], None] | None = None):
        self.scheduler = check_scheduler(scheduler, jobs)
        self.jobs = jobs
        self.retries = retries
        self.announce = announce or (lambda line: print(line, file=sys.stderr))
        self.client = None
        self.cluster = None

    def __enter__(self) -> "Executor":
        if self.scheduler == "none":
            return self
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler == "local":
            env = {name: "1" for name in THREAD_VARIABLES}
            with dask.config.set(LOCAL_WORKER_CONFIG):  # the nannies hand this config to their workers
                self.cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                            dashboard_address=":0", env=env)
                self.client = Client(self.cluster)
            self.announce(f"enginedyn: Dask LocalCluster of {self.jobs} worker(s); dashboard {self.client.dashboard_link}")
        else:
            try:
                self.client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"scheduler: cannot connect to {self.scheduler!r} ({exc.__class__.__name__}: {exc})") from None
            self.announce(f"enginedyn: Dask scheduler {self.scheduler}; dashboard {self.client.dashboard_link}")
        self.client.register_plugin(PinThreads())
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def run(self, function: Callable[[Any], Any], chunks: Sequence[tuple[str, Any]],
            on_result: Callable[[str, Any], None], on_error: Callable[[str, BaseException], None], *,
            weights: Sequence[int] | None = None, progress: bool | None = None, desc: str = "batch",
            unit: str = "it") -> None:
        """Run ``function(payload)`` for every chunk ``(name, payload)``.

        Parameters
        ----------
        function : callable
            A module-level function (picklable by reference) of one payload.
        chunks : sequence of (str, object)
            The chunks: a unique name and the payload (plain Python values).
        on_result, on_error : callable
            Called in this process as each chunk finishes: ``on_result(name, result)``, or
            ``on_error(name, exception)`` for a chunk that raised or whose workers kept dying.
        weights : sequence of int, optional
            Items per chunk (points, traces), for the progress bar; default 1 each.
        progress : bool, optional
            Show a progress bar with the rate and the time left (default: only on a terminal).
        desc, unit : str
            Label and unit of the progress bar.
        """
        from tqdm import tqdm

        weights = list(weights) if weights is not None else [1] * len(chunks)
        weight = dict(zip((name for name, _ in chunks), weights))
        bar = tqdm(total=sum(weights), desc=desc, unit=unit, disable=(None if progress is None else not progress),
                   smoothing=0.1)
        try:
            if self.client is None:
                for name, payload in chunks:
                    try:
                        result = function(payload)
                    except (KeyboardInterrupt, SystemExit):
                        raise
                    except Exception as exc:  # noqa: BLE001 - a chunk's failure is recorded, the batch goes on
                        on_error(name, exc)
                    else:
                        on_result(name, result)
                    bar.update(weight[name])
                return
            from distributed import as_completed

            futures = {}
            for name, payload in chunks:
                future = self.client.submit(function, payload, key=f"enginedyn-{name}-{time.time_ns()}", pure=False,
                                            retries=self.retries)
                futures[future] = name
            try:
                for future in as_completed(futures):
                    name = futures[future]
                    try:
                        result = future.result()
                    except Exception as exc:  # noqa: BLE001 - incl. KilledWorker after the retries
                        on_error(name, exc)
                    else:
                        on_result(name, result)
                    bar.update(weight[name])
                    future.release()
            finally:
                for future in futures:
                    if not future.done():
                        future.cancel()
        finally:
            bar.close()
