"""One BLAS thread for the library's own linear algebra.

The dense blocks of a solve are small (Floquet blocks of 10-100 rows, covariance matrices of a
few dozen): a second BLAS thread costs more in synchronisation than it gains, and under
``--jobs N`` or a Dask cluster it takes a core from another solve. Every public solver runs
under :func:`single_threaded`, which limits numpy's BLAS/OpenMP pools to
``ENGINEDYN_BLAS_THREADS`` threads (default 1) for the call and restores the caller's limits
after it (docs/performance.md).
"""

from __future__ import annotations

import functools
import os
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)
_CONTROLLER = None


def blas_threads() -> int:
    """The thread limit of the library's calls: ``ENGINEDYN_BLAS_THREADS`` (a positive integer), else 1."""
    text = os.environ.get("ENGINEDYN_BLAS_THREADS", "1").strip()
    if not text.isdigit() or int(text) < 1:
        from .errors import InputError

        raise InputError(f"ENGINEDYN_BLAS_THREADS: expected a positive integer, got {text!r}")
    return int(text)


def single_threaded(function: F) -> F:
    """Run ``function`` with the BLAS/OpenMP pools limited to :func:`blas_threads` threads."""

    @functools.wraps(function)
    def limited(*args, **kwargs):
        global _CONTROLLER
        if _CONTROLLER is None:  # after numpy and CasADi have loaded their libraries
            from threadpoolctl import ThreadpoolController

            _CONTROLLER = ThreadpoolController()
        with _CONTROLLER.limit(limits=blas_threads()):
            return function(*args, **kwargs)

    return limited  # type: ignore[return-value]
