"""Natural frequencies and mode shapes of a free torsional chain; the engine's chain; Campbell data.

The chain is a row of rigid inertias ``J_0 .. J_n`` joined by torsional springs ``k_i`` between
``J_i`` and ``J_{i+1}``, free at both ends (no spring to ground), undamped. Its modes solve the
generalized symmetric eigenproblem ``K v = w^2 M v`` with ``M = diag(J)`` and the tridiagonal
``K``; with ``M`` diagonal it is solved as the standard symmetric problem
``(M^-1/2 K M^-1/2) y = w^2 y``, ``v = M^-1/2 y`` (numpy ``eigh``).

For the engine (docs/model.md section 5, flexible model) the chain is throw 1 .. throw N, then the load: each
throw carries the cycle mean of its ``I_E`` (``I0`` when ``inertia: constant``), throw 1 also
the valve train ``I_V``; throws are joined by ``k1``, throw N to the load ``I_L`` by ``k0``.

With viscous dampers (:func:`damped_chain_modes`, :func:`modal_damping`) the modes are the
complex eigenvalue pairs ``lambda`` of ``M q'' + C q' + K q = 0``: natural frequency ``|lambda|``
and damping ratio ``-Re(lambda)/|lambda|``, exact for any damping matrix (not only proportional).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from ..config import Config
from ..errors import ModelError
from ..models import EngineModel
from ..models.base import model_and_parameters

#: Engine orders of the Campbell diagram: 0.5, 1.0, ..., 12.0 (a four-stroke cycle is two revolutions).
CAMPBELL_ORDERS = tuple(0.5 * k for k in range(1, 25))


def chain_modes(inertias: Sequence[float], stiffnesses: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """All modes of a free, undamped torsional chain, the rigid-body mode included.

    Parameters
    ----------
    inertias
        ``J_0 .. J_n`` [kg m^2], each > 0; at least two.
    stiffnesses
        ``k_0 .. k_{n-1}`` [N m/rad], each > 0; ``k_i`` joins ``J_i`` and ``J_{i+1}``.

    Returns
    -------
    omega : ndarray, shape (n + 1,)
        Natural circular frequencies [rad/s], ascending; ``omega[0] = 0`` is the rigid-body
        mode (set exactly to 0; its shape is exactly uniform).
    shapes : ndarray, shape (n + 1, n + 1)
        Mode shapes as columns, mass-normalized (``shapes.T @ diag(J) @ shapes = I``), each
        signed so that its largest-magnitude entry is positive.
    """
    j = np.asarray(inertias, dtype=float)
    k = np.asarray(stiffnesses, dtype=float)
    if j.ndim != 1 or j.size < 2:
        raise ValueError(f"chain_modes: need at least two inertias, got {j.size}")
    if k.shape != (j.size - 1,):
        raise ValueError(f"chain_modes: {j.size} inertias need {j.size - 1} stiffnesses, got {k.size}")
    if not (np.all(np.isfinite(j)) and np.all(j > 0)):
        raise ValueError(f"chain_modes: inertias must be finite and > 0, got {j.tolist()}")
    if not (np.all(np.isfinite(k)) and np.all(k > 0)):
        raise ValueError(f"chain_modes: stiffnesses must be finite and > 0, got {k.tolist()}")
    stiffness = _chain_matrix(k)
    scale = 1.0 / np.sqrt(j)
    eigenvalues, y = np.linalg.eigh(scale[:, None] * stiffness * scale[None, :])
    shapes = scale[:, None] * y
    # the null space of K is exactly the uniform rotation: state it exactly
    eigenvalues[0] = 0.0
    shapes[:, 0] = 1.0 / math.sqrt(j.sum())
    for m in range(j.size):
        if shapes[np.argmax(np.abs(shapes[:, m])), m] < 0:
            shapes[:, m] *= -1.0
    return np.sqrt(np.clip(eigenvalues, 0.0, None)), shapes


def _chain_matrix(links: np.ndarray) -> np.ndarray:
    """The tridiagonal matrix of elements ``links[i]`` joining coordinates i and i + 1 (K or C)."""
    matrix = np.zeros((links.size + 1, links.size + 1))
    for i, value in enumerate(links):
        matrix[i : i + 2, i : i + 2] += value * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return matrix


def damped_chain_modes(inertias: Sequence[float], stiffnesses: Sequence[float], dampers: Sequence[float],
                       absolute: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies and damping ratios of the oscillating modes of a viscously damped free chain.

    Parameters
    ----------
    inertias, stiffnesses
        As for :func:`chain_modes`.
    dampers
        ``c_0 .. c_{n-1}`` [N m s/rad], each >= 0: ``c_i`` in parallel with ``k_i``.
    absolute
        Dampers from each inertia to ground [N m s/rad], each >= 0 (default none).

    Returns
    -------
    omega : ndarray
        ``|lambda|`` [rad/s] of the eigenvalues ``lambda`` with ``Im(lambda) > 0``, ascending (the
        rigid-body mode and overdamped modes have none; with light damping there are n of them).
    zeta : ndarray
        Their damping ratios ``-Re(lambda)/|lambda|``.
    """
    chain_modes(inertias, stiffnesses)  # validates the chain
    j = np.asarray(inertias, dtype=float)
    c = np.asarray(dampers, dtype=float)
    ground = np.zeros(j.size) if absolute is None else np.asarray(absolute, dtype=float)
    for name, values, size in (("dampers", c, j.size - 1), ("absolute dampers", ground, j.size)):
        if values.shape != (size,) or not (np.all(np.isfinite(values)) and np.all(values >= 0)):
            raise ValueError(f"damped_chain_modes: need {size} finite {name} >= 0, got {values.tolist()}")
    stiffness = _chain_matrix(np.asarray(stiffnesses, dtype=float))
    damping = _chain_matrix(c) + np.diag(ground)
    n = j.size
    state = np.block([[np.zeros((n, n)), np.eye(n)], [-stiffness / j[:, None], -damping / j[:, None]]])
    lam = np.linalg.eigvals(state)
    scale = float(np.max(np.abs(lam)))
    # the undamped rigid-body mode is a double zero, split by rounding into roots of |lambda| ~ 1e-8 scale
    lam = lam[(lam.imag > 1e-9 * scale) & (np.abs(lam) > 1e-6 * scale)]
    lam = lam[np.argsort(np.abs(lam))]
    return np.abs(lam), -lam.real / np.abs(lam)


def mean_throw_inertia(config: Config | EngineModel, parameters: Mapping[str, float] | None = None) -> float:
    """Cycle mean of one throw's equivalent inertia ``I_E`` [kg m^2] (``I0`` for ``inertia: constant``).

    The mean of the exact ``I_E(alpha)`` over a revolution (trapezoid rule on 720 points, exact
    to rounding for this smooth periodic function); it differs from the Sec. 4 ``I0`` by the
    rod's residual inertia ``I2 <Lambda^2>`` and terms of order ``lambda^2``.

    Parameters
    ----------
    config : Config or EngineModel
        A validated config or a built model (its parameter vector ``p0``).
    parameters : dict, optional
        ``{dotted key: value}`` replacing entries of the parameter vector (SI).
    """
    return _mean_throw_inertia(*model_and_parameters(config, parameters))


def _mean_throw_inertia(model: EngineModel, p: np.ndarray) -> float:
    if model.functions.structure.inertia == "constant":
        return model.derived(p)["mean_inertia"]
    from ..physics.kinematics import sampled_inertia

    engine = model.section("engine", p)
    return float(np.mean(sampled_inertia(engine, np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False))))


def engine_chain(config: Config | EngineModel,
                 parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """The torsional chain of a flexible engine: (inertias [kg m^2], stiffnesses [N m/rad], names).

    Parameters
    ----------
    config, parameters
        As for :func:`mean_throw_inertia`.

    Raises
    ------
    ModelError
        For a rigid config (no flexible chain).
    """
    return _engine_chain(*model_and_parameters(config, parameters))


def _engine_chain(model: EngineModel, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    if model.kind != "flexible":
        raise ModelError(f"modes: model {model.kind!r} has no flexible chain (needs model: flexible with a crankshaft section)")
    n = model.cylinders
    i0 = _mean_throw_inertia(model, p)
    inertias = np.full(n + 1, i0)
    inertias[0] += model.section("engine", p).valvetrain_inertia
    inertias[n] = model.derived(p)["load_inertia"]
    if inertias[n] <= 0.0:
        raise ModelError("modes: the load inertia I_L is 0; give load.flywheel_inertia or a load inertia")
    cs = model.section("crankshaft", p)
    stiffnesses = np.array(([cs.throw_stiffness] * (n - 1) if n > 1 else []) + [cs.output_stiffness], dtype=float)
    names = tuple(f"theta_{j + 1}" for j in range(n)) + ("psi",)
    return inertias, stiffnesses, names


def modal_damping(config: Config | EngineModel,
                  parameters: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [Hz] and damping ratios of the elastic modes of a flexible engine's chain.

    The chain of :func:`engine_chain` with the model's viscous dampers: ``c1`` between throws and
    ``c0`` from throw N to the load (``crankshaft.*`` as values or ratios, docs/model.md
    section 5), ``engine.cylinder_damping`` from every throw and ``load.damping`` plus the linear
    load coefficient ``gamma0`` from the load to ground (the quadratic drag is left out).

    Parameters
    ----------
    config, parameters
        As for :func:`mean_throw_inertia`.
    """
    model, p = model_and_parameters(config, parameters)
    inertias, stiffnesses, _ = _engine_chain(model, p)
    derived = model.derived(p)
    n = model.cylinders
    dampers = [derived["throw_damping"]] * (n - 1) + [derived["output_damping"]]
    absolute = [model.value("engine.cylinder_damping", p)] * n + [model.value("load.damping", p) + derived["load_linear"]]
    omega, zeta = damped_chain_modes(inertias, stiffnesses, dampers, absolute)
    return omega / (2.0 * math.pi), zeta


def campbell_crossings(frequencies_hz: Sequence[float], orders: Sequence[float] = CAMPBELL_ORDERS) -> list[dict]:
    """Engine speeds at which an engine order excites a natural frequency.

    Order ``nu`` has frequency ``nu * Omega / (2 pi)`` at speed ``Omega``, so it crosses mode
    ``f`` at ``Omega = 2 pi f / nu``.

    Returns
    -------
    list of dict
        ``{"mode", "order", "frequency_hz", "speed_rad_s", "speed_rpm"}`` sorted by speed; modes
        numbered 1.. in the order of ``frequencies_hz`` (elastic modes only).
    """
    rows = []
    for m, f in enumerate(frequencies_hz, start=1):
        for nu in orders:
            speed = 2.0 * math.pi * f / nu
            rows.append({"mode": m, "order": float(nu), "frequency_hz": float(f),
                         "speed_rad_s": speed, "speed_rpm": speed * 30.0 / math.pi})
    return sorted(rows, key=lambda r: r["speed_rad_s"])


def modes(config: Config | EngineModel, *, parameters: Mapping[str, float] | None = None):
    """Modal analysis of a flexible engine's torsional chain with mean inertias (``enginedyn modes``).

    Parameters
    ----------
    config
        A validated flexible config or its built model (the values of its parameter vector).
    parameters
        ``{dotted key: value}`` replacing entries of the parameter vector (SI; no rebuild), e.g.
        ``{"crankshaft.output_stiffness": 2e5}``.

    Returns
    -------
    ModalResult
        Elastic natural frequencies [Hz] and mode shapes (the rigid-body mode reported apart),
        the chain used and the Campbell crossings of orders 0.5 .. 12.
    """
    from ..results import ModalResult

    model, p = model_and_parameters(config, parameters)
    inertias, stiffnesses, names = _engine_chain(model, p)
    omega, shapes = chain_modes(inertias, stiffnesses)
    unit = shapes / np.max(np.abs(shapes), axis=0)
    frequencies_hz = omega[1:] / (2.0 * math.pi)
    return ModalResult(
        natural_frequencies_hz=frequencies_hz,
        mode_shapes=unit[:, 1:].T,
        coordinates=names,
        inertias=inertias,
        stiffnesses=stiffnesses,
        campbell_orders=np.array(CAMPBELL_ORDERS),
        campbell=campbell_crossings(frequencies_hz),
        config_name=model.config.name,
    )
