"""The linearized 2-DOF model in time (paper Fig. 5b): Eq. (14) as printed, and a reduced variant.

**Eq. (14)** (:func:`simulate_eq14`): both coordinates ``x1 = theta - theta0``, ``x2 = psi - theta0``
about the rigid rotation ``theta0 = Omega t`` at a *given* speed ``Omega`` (the paper's omega; for
Fig. 5b the speed of (26)), ``E = eps I0``::

    (J1 - E cos 2 theta0) x1'' + c0 (x1' - x2') + k0 (x1 - x2) = M_D(theta0) - c_d Omega
        - E Omega^2 sin 2 theta0 - E (2 Omega sin 2 theta0 x1' + 2 Omega^2 cos 2 theta0 x1)
        + 1/2 I_1 Omega^2 sin theta0 + 3/2 I_3 Omega^2 sin 3 theta0
    J2 x2'' + c0 (x2' - x1') + k0 (x2 - x1) = -M_R(Omega) - c_L Omega

(``f_0``, ``f_1`` of Eq. 14 in SI units; ``I_1``, ``I_3`` the exact ``I_E``'s coefficients, the
paper's ``lambda (3 sin 3 theta0 - sin theta0)`` term). It is the first-order expansion of Eqs.
(4), (5) in ``x`` except for the terms of the paper's higher orders: the gas stiffness
``M_D'(theta0) x1``, the absolute dampers ``c_d x1'``, ``(c_L + M_R'(Omega)) x2'`` and the ``lambda``
parts of the parametric terms. Off the speed of (19) its rigid mode gets a constant net torque,
which only the mean of the parametric terms on the response can take (docs/linear_analysis.md
section 10: near and above omega ~ 1 it does; below omega ~ 1/2 the response is unbounded).

**Reduced model with (26)** (:func:`simulate_linearized`): the shaft mode ``x = (1, -r) u`` of
Eq. (14) (twist ``(1 + r) u``) and, in place of the rigid mode, the mean speed ``Omega`` as a state
that obeys (26) (``SpeedEquation`` of :mod:`enginedyn.analysis.multiple_scales`)::

    (m2 - E cos 2 theta0) u'' + c22(Omega) u' + k0 (1 + r)^2 u = M_D(theta0) - c_d Omega
        - E Omega^2 sin 2 theta0 + 1/2 I_1 Omega^2 sin theta0 + r (M_R(Omega) + c_L Omega)
        - E (2 Omega sin 2 theta0 u' + 2 Omega^2 cos 2 theta0 u)
    (J1 + J2) Omega' = p_eff V_d / (4 pi) - (rigid losses)(Omega) - c_P(Omega) u'^2 / Omega
    theta0' = Omega

``M_D`` is the whole ideal-cycle torque, ``c_P u'^2`` the dampers' power on the vibration
(:meth:`LinearizedModel.vibration_damping`; its cycle mean is the vibration term of (26)). Without
the rigid mode it has no ``E cos 2 theta0`` coupling between the modes; it also drops the
``sin 3 theta0`` term.
With ``fixed_speed`` the speed equation is off.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..errors import InputError, apply_failure_policy, check_failure_policy
from ..models.linearized import LinearizedModel
from ..physics import cycle
from ..results import SimulationResult
from ..solvers.simulate import cvodes_integrator, last_cycle_mean_speed
from .multiple_scales import ResponsePoint, zero_order_solution

STATE_NAMES = ("theta0", "omega", "u", "u_dot")
#: States of :func:`simulate_eq14`.
EQ14_STATE_NAMES = ("theta0", "x1", "x2", "x1_dot", "x2_dot")


@dataclass(frozen=True, eq=False)
class _Ode:
    """``x' = rhs(x, p)`` with ``x = (theta0, Omega, u, u')`` and ``p = (p_eff, 1 | 0)`` (speed
    equation on or off), for CVODES."""

    x: ca.SX
    p: ca.SX
    rhs: ca.Function


@lru_cache(maxsize=8)
def _ode(model: LinearizedModel) -> _Ode:
    """The equations of the module docstring in CasADi SX, built once per model."""
    theta0, omega, u, du = (ca.SX.sym(n) for n in STATE_NAMES)
    p_eff, free = ca.SX.sym("p_eff"), ca.SX.sym("free")
    r, e = model.ratio, model.epsilon * model.I0
    forcing = (cycle.driving_torque(cycle.cycle_angle(theta0, 0.0), p_eff, model.cylinder) - model.c_d * omega
               - e * omega**2 * ca.sin(2 * theta0) + 0.5 * model.I1 * omega**2 * ca.sin(theta0)
               + r * (model.rigid_losses(omega) - model.c_d * omega))
    shaft = (forcing - model.modal_damping(omega) * du - model.k0 * (1 + r) ** 2 * u
             - e * (2 * omega * ca.sin(2 * theta0) * du + 2 * omega**2 * ca.cos(2 * theta0) * u))
    speed = (model.mean_torque(p_eff) - model.rigid_losses(omega)
             - model.vibration_damping(omega) * du**2 / omega) / (model.J1 + model.J2)
    x, p = ca.vertcat(theta0, omega, u, du), ca.vertcat(p_eff, free)
    rhs = ca.vertcat(omega, free * speed, du, shaft / (model.modal_mass - e * ca.cos(2 * theta0)))
    return _Ode(x=x, p=p, rhs=ca.Function("linearized", [x, p], [rhs], ["x", "p"], ["x_dot"]))


def eq14_rhs(model: LinearizedModel) -> ca.Function:
    """Eq. (14) (module docstring) as ``x' = rhs(x, p)``, ``x`` = :data:`EQ14_STATE_NAMES`,
    ``p = (p_eff [Pa], Omega [rad/s])``."""
    return _eq14_ode(model).rhs


@lru_cache(maxsize=8)
def _eq14_ode(model: LinearizedModel) -> _Ode:
    """Eq. (14) in CasADi SX, built once per model; ``theta0`` is a state with ``theta0' = Omega``."""
    theta0, x1, x2, v1, v2 = (ca.SX.sym(n) for n in EQ14_STATE_NAMES)
    p_eff, omega = ca.SX.sym("p_eff"), ca.SX.sym("Omega")
    e, c0, k0 = model.epsilon * model.I0, model.c0, model.k0
    s2, c2 = ca.sin(2 * theta0), ca.cos(2 * theta0)
    throw = (cycle.driving_torque(cycle.cycle_angle(theta0, 0.0), p_eff, model.cylinder) - model.c_d * omega
             - e * omega**2 * s2 - e * (2 * omega * s2 * v1 + 2 * omega**2 * c2 * x1)
             + 0.5 * model.I1 * omega**2 * ca.sin(theta0) + 1.5 * model.I3 * omega**2 * ca.sin(3 * theta0)
             - c0 * (v1 - v2) - k0 * (x1 - x2))
    load = -(model.rigid_losses(omega) - model.c_d * omega) - c0 * (v2 - v1) - k0 * (x2 - x1)
    x, p = ca.vertcat(theta0, x1, x2, v1, v2), ca.vertcat(p_eff, omega)
    rhs = ca.vertcat(omega, v1, v2, throw / (model.J1 - e * c2), load / model.J2)
    return _Ode(x=x, p=p, rhs=ca.Function("eq14", [x, p], [rhs], ["x", "p"], ["x_dot"]))


def eq14_initial_state(model: LinearizedModel, point: ResponsePoint) -> np.ndarray:
    """:data:`EQ14_STATE_NAMES` at the firing TDC on the zero-order solution of a constant solution."""
    x, dx = zero_order_solution(model, point, 0.0)
    return np.array([0.0, x[0, 0], x[1, 0], dx[0, 0], dx[1, 0]])


def simulate_eq14(model: LinearizedModel, p_eff: float, omega: float, duration: float, x0: np.ndarray, *,
                  dt: float = 1e-4, rtol: float = 1e-10, atol: float = 1e-10) -> SimulationResult:
    """March Eq. (14) at the speed ``omega`` [rad/s] from ``x0`` (:data:`EQ14_STATE_NAMES`, e.g.
    :func:`eq14_initial_state`).

    Parameters
    ----------
    p_eff
        Mean effective pressure [Pa].
    omega
        Speed of the rigid rotation ``theta0 = omega t`` [rad/s].
    duration, dt
        Simulated time and output sample interval [s].
    rtol, atol
        CVODES tolerances.

    Returns
    -------
    SimulationResult
        States, outputs ``twist`` (``x1 - x2`` [rad]) and ``speed`` (load, ``omega + x2'`` [rad/s]),
        summary ``mean_speed`` (of the load over the last 720 deg of ``theta0``).
    """
    if not omega > 0:
        raise InputError(f"simulate_eq14: omega must be > 0 rad/s, got {omega!r}")
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (len(EQ14_STATE_NAMES),) or not np.all(np.isfinite(x0)):
        raise InputError(f"simulate_eq14: x0 must be {len(EQ14_STATE_NAMES)} finite values ({', '.join(EQ14_STATE_NAMES)})")
    steps = max(1, round(duration / dt))
    integrator = cvodes_integrator(_eq14_ode(model), float(dt), steps, rtol, atol)
    xs = np.asarray(integrator(x0=x0, p=[p_eff, omega])["xf"])
    xs = np.column_stack([x0, xs])
    t = dt * np.arange(steps + 1)
    states = dict(zip(EQ14_STATE_NAMES, xs))
    speed = omega + states["x2_dot"]
    outputs = {"twist": states["x1"] - states["x2"], "speed": speed}
    summary = {"t": float(t[-1]), "mean_speed": last_cycle_mean_speed(t, states["theta0"], speed),
               "omega": float(omega), "p_eff": float(p_eff), "model": "eq14",
               "config": model.config_name}
    return SimulationResult(t=t, states=states, outputs=outputs, info=summary, reference="theta0")


def initial_state(model: LinearizedModel, point: ResponsePoint) -> np.ndarray:
    """``(theta0, Omega, u, u')`` at the firing TDC on the zero-order solution of a constant solution."""
    x, dx = zero_order_solution(model, point, 0.0)
    scale = 1.0 + model.ratio
    return np.array([0.0, point.mean_speed, (x[0, 0] - x[1, 0]) / scale, (dx[0, 0] - dx[1, 0]) / scale])


def simulate_linearized(model: LinearizedModel, p_eff: float, duration: float, x0: np.ndarray, *,
                        fixed_speed: bool = False, dt: float = 1e-4, rtol: float = 1e-10,
                        atol: float = 1e-10) -> SimulationResult:
    """March the reduced linearized model with (26) from ``x0`` (:data:`STATE_NAMES`, e.g. :func:`initial_state`).

    Parameters
    ----------
    p_eff
        Mean effective pressure [Pa].
    duration, dt
        Simulated time and output sample interval [s].
    fixed_speed
        Keep ``Omega`` at its initial value (Eq. 14 at a given speed; no speed equation).

    Returns
    -------
    SimulationResult
        States, outputs ``twist`` (theta - psi [rad]), ``speed`` (load, ``Omega - r u'`` [rad/s])
        and ``vibration_power`` (``c_P u'^2`` [W]), summary ``mean_speed`` (last 720 deg of ``theta0``).
    """
    steps = max(1, round(duration / dt))
    integrator = cvodes_integrator(_ode(model), float(dt), steps, rtol, atol)
    xs = np.asarray(integrator(x0=x0, p=[p_eff, 0.0 if fixed_speed else 1.0])["xf"])
    xs = np.column_stack([np.asarray(x0, dtype=float), xs])
    t = dt * np.arange(steps + 1)
    states = dict(zip(STATE_NAMES, xs))
    outputs = {"twist": (1.0 + model.ratio) * states["u"], "speed": states["omega"] - model.ratio * states["u_dot"],
               "vibration_power": model.vibration_damping(states["omega"]) * states["u_dot"] ** 2}
    summary = {"t": float(t[-1]), "mean_speed": last_cycle_mean_speed(t, states["theta0"], states["omega"]),
               "p_eff": float(p_eff), "fixed_speed": fixed_speed, "model": "reduced", "config": model.config_name}
    return SimulationResult(t=t, states=states, outputs=outputs, info=summary, reference="theta0")


def steady_response(model: LinearizedModel, p_eff: float, point: ResponsePoint, *, settle: float = 0.2,
                    cycles: int = 2, dt: float = 1e-4, tolerance: float = 1e-8, max_iterations: int = 30,
                    on_failure: str = "raise") -> SimulationResult:
    """The periodic response of the linearized model with (26) near a constant solution ``point``.

    Its mean speed balances the speed equation on the vibration's actual power,
    ``p_eff V_d/(4 pi) = (rigid losses)(Omega) + <c_P u'^2>/Omega`` (secant iteration from
    ``point.mean_speed``); ``<.>`` is the mean over the last ``cycles`` engine cycles of a run at
    that fixed speed from the zero-order solution, ``settle`` s long (the vibration decays in
    ``2 m2/c22`` ~ 0.02 s here).

    Parameters
    ----------
    model : LinearizedModel
        The linearized 2-DOF model.
    p_eff : float
        Mean effective pressure [Pa].
    point : ResponsePoint
        The constant solution of the slow flow to start from.
    settle : float
        Length of each run at a fixed speed [s].
    cycles : int
        Engine cycles at the end of a run that the power is averaged over.
    dt : float
        Output sample interval [s].
    tolerance : float
        Relative change of the speed that ends the secant iteration.
    max_iterations : int
        Secant steps at most.
    on_failure : {"raise", "warn", "ignore"}
        When the iteration does not settle: raise :class:`ConvergenceError` (its ``.result`` the
        last run), warn with :class:`ConvergenceWarning` and return that run, or return it silently.

    Returns
    -------
    SimulationResult
        The run at the balanced speed (its ``mean_speed`` [rad/s]).
    """
    check_failure_policy(on_failure)

    def run(omega: float) -> tuple[float, SimulationResult]:
        x0 = initial_state(model, point)
        x0[1] = omega
        history = simulate_linearized(model, p_eff, settle, x0, fixed_speed=True, dt=dt)
        balance = model.mean_torque(p_eff) - model.rigid_losses(omega) - history.cycle_mean("vibration_power", cycles) / omega
        return balance, history

    w0, w1 = point.mean_speed, point.mean_speed * (1.0 + 1e-3)
    (g0, _), (g1, history) = run(w0), run(w1)
    for _ in range(max_iterations):
        if abs(w1 - w0) <= tolerance * abs(w1):
            return history
        w0, w1, g0 = w1, w1 - g1 * (w1 - w0) / (g1 - g0), g1
        g1, history = run(w1)
    return apply_failure_policy(history, on_failure, "steady_response: the speed balance did not converge "
                                f"near {point.mean_speed:.6g} rad/s")
