"""Discretization error of a steady state, and the mesh that meets a tolerance (docs/steady_state.md).

The estimate of an orbit's error on K intervals is its largest difference to the orbit on 2K
intervals (warm-started from it), sampled at the fine orbit's nodes, relative per orbit state:
the speed that advances the angle against the mean speed, every other state against its own
largest magnitude over the cycle. Gauss-Legendre collocation of degree d converges as h^(d+1)
between its nodes, so the error of the coarse orbit is that difference times
2^(d+1) / (2^(d+1) - 1) (for d = 4: 1.03).

With a tolerance the interval count is halved while the estimate holds, or doubled until it
does (``solver.error_tolerance``, ``steady --error-tolerance``); the orbit returned is the one
whose estimate holds, the estimate in its ``discretization_error``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..errors import ConfigError, InputError
from ..results import PeriodicOrbit
from .collocation import GaussLegendre, interpolate_nodes, node_angles

#: Largest interval count the refinement goes to (the schema's limit of ``solver.intervals``).
MAX_INTERVALS = 4096
#: Floor of a state's magnitude, relative to the largest of all states, that keeps a state that
#: stays near zero (the twist of a stiff shaft) from dividing by rounding.
SCALE_FLOOR = 1e-9


def resolved_tolerance(given: float | None, configured: float | None) -> float | None:
    """The error tolerance of a run: ``given``, else the config's ``solver.error_tolerance``
    (``configured``), else None (no control); :class:`InputError` unless it is > 0."""
    tolerance = configured if given is None else given
    if tolerance is not None and not tolerance > 0:
        raise InputError(f"error tolerance: must be > 0, got {tolerance}")
    return tolerance


def orbit_difference(coarse: PeriodicOrbit, fine: PeriodicOrbit) -> float:
    """Largest relative difference of two orbits of one engine on different meshes.

    Parameters
    ----------
    coarse, fine : PeriodicOrbit
        Converged orbits (any meshes); ``coarse`` is sampled at the nodes of ``fine``.

    Returns
    -------
    float
        ``max_i max_s |y_coarse,i(s) - y_fine,i(s)| / scale_i``: the speed state scaled by the
        mean speed, the other states by their largest magnitude on ``fine`` (dimensionless).
    """
    fine_values = np.asarray(fine.node_values, dtype=float)
    ny = fine_values.shape[-1]
    s = node_angles(GaussLegendre(int(fine.degree)), np.asarray(fine.mesh)).ravel()
    y_coarse = interpolate_nodes(GaussLegendre(int(coarse.degree)), np.asarray(coarse.node_values, dtype=float),
                                 np.asarray(coarse.mesh), s)
    y_fine = fine_values.reshape(-1, ny)
    scale = np.max(np.abs(y_fine), axis=0)
    scale[-1] = abs(fine.mean_speed)
    scale = np.maximum(scale, SCALE_FLOOR * scale.max())
    return float(np.max(np.abs(y_coarse - y_fine) / scale))


def error_of_coarse(difference: float, degree: int) -> float:
    """The coarse orbit's error estimate from its difference to the once-refined one (h^(d+1))."""
    gain = 2.0 ** (degree + 1)
    return difference * gain / (gain - 1.0)


def with_estimate(coarse: PeriodicOrbit, fine: PeriodicOrbit) -> PeriodicOrbit:
    """``coarse`` with its ``discretization_error`` estimated against ``fine`` (2x its intervals)."""
    return replace(coarse, discretization_error=error_of_coarse(orbit_difference(coarse, fine), int(coarse.degree)))


def meeting_tolerance(solve: Callable[[int, PeriodicOrbit | None], PeriodicOrbit], intervals: int,
                      tolerance: float) -> PeriodicOrbit:
    """The orbit on the fewest intervals (``intervals`` times a power of 2) whose estimate holds.

    Parameters
    ----------
    solve : callable
        ``solve(K, guess)``: the steady state on K intervals (the ``solver.intervals`` setting; a
        flexible engine adds its short kink intervals), warm-started from ``guess`` (or cold with
        ``None``); raises :class:`ConfigError` when K cannot resolve the engine.
    intervals : int
        The interval count to start from.
    tolerance : float
        The largest accepted estimate (relative, as :func:`orbit_difference`).

    Returns
    -------
    PeriodicOrbit
        With ``discretization_error``; ``converged`` False and the reason in ``status`` when a
        solve failed or 4096 intervals do not meet the tolerance.
    """
    n = intervals
    coarse = solve(n, None)
    if not coarse.converged:
        return coarse
    fine = solve(2 * n, coarse)
    if not fine.converged:
        return replace(coarse, converged=False, status=f"the refined solve on {2 * n} intervals failed: {fine.status}")
    coarse = with_estimate(coarse, fine)
    if coarse.discretization_error <= tolerance:
        while n % 2 == 0:
            try:
                coarser = solve(n // 2, coarse)
            except ConfigError:  # fewer intervals than kink-to-kink segments
                break
            if not coarser.converged:
                break
            coarser = with_estimate(coarser, coarse)
            if coarser.discretization_error > tolerance:
                break
            coarse, n = coarser, n // 2
        return coarse
    while coarse.discretization_error > tolerance:
        if 4 * n > MAX_INTERVALS:
            return replace(coarse, converged=False,
                           status=f"error tolerance {tolerance:.3g} not met: estimate {coarse.discretization_error:.3g} "
                                  f"on {n} intervals, and {MAX_INTERVALS} intervals is the limit")
        finer = solve(4 * n, fine)
        if not finer.converged:
            return replace(coarse, converged=False,
                           status=f"the refined solve on {4 * n} intervals failed: {finer.status}")
        coarse, fine, n = with_estimate(fine, finer), finer, 2 * n
    return coarse
