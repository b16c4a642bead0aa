"""The library's solvers run with one BLAS thread and give the caller's limit back."""

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import enginedyn
import enginedyn.batch
from enginedyn.blas import blas_threads, single_threaded
from enginedyn.errors import InputError


def _blas_threads_now() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_a_solver_call_runs_on_one_blas_thread_and_restores_the_callers_limit(monkeypatch):
    from enginedyn.solvers import periodic

    seen = []
    original = periodic.periodic_orbit

    def spy(*args, **kwargs):
        seen.append(_blas_threads_now())
        return original(*args, **kwargs)

    monkeypatch.setattr(periodic, "periodic_orbit", spy)
    with threadpool_limits(limits=2):  # a caller that allows two threads
        before = _blas_threads_now()
        if not before or max(before) < 2:
            pytest.skip("numpy's BLAS here does not take two threads")
        orbit = enginedyn.steady_state(enginedyn.load_config("single_cylinder_2dof.yaml"))
        assert _blas_threads_now() == before
    assert orbit.converged and seen and all(threads == [1] * len(threads) for threads in seen)


@pytest.mark.parametrize("function", [enginedyn.steady_state, enginedyn.continuation, enginedyn.identify_misfire,
                                      enginedyn.sensitivity, enginedyn.simulate, enginedyn.engine_map,
                                      enginedyn.batch.identify_batch])
def test_every_public_solver_is_limited(function):
    assert getattr(function, "__wrapped__", None) is not None


def test_the_limit_is_set_by_the_environment(monkeypatch):
    inside = []
    probe = single_threaded(lambda: inside.append(np.asarray(_blas_threads_now())))
    monkeypatch.setenv("ENGINEDYN_BLAS_THREADS", "1")
    probe()
    assert blas_threads() == 1 and np.all(inside[-1] == 1)
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("ENGINEDYN_BLAS_THREADS", bad)
        with pytest.raises(InputError, match="ENGINEDYN_BLAS_THREADS"):
            probe()
