"""First-order multiple scales of the linearized 2-DOF model near the primary resonance omega ~ 1.

With ``omega = Omega/omega0 = 1 + eps sigma`` and the shaft mode ``u`` (``x1 = u``, ``x2 = -r u``)
written ``u = a cos(Omega t - gamma)``, the slow flow in ``T1 = eps omega0 t`` is (paper Eqs. 21, 22)::

    a'       = q1 a + q2 a sin 2 gamma + q3 sin gamma - q4 cos gamma
    a gamma' = sigma a + q2 a cos 2 gamma + q4 sin gamma + q3 cos gamma

with (``m2 = J1 (1 + r)`` the modal mass, ``c22`` the modal damping, ``G = g_c - i g_s`` the
order-1 torque on the throw)::

    q1 = -c22 / (2 m2 eps omega0)           (damping)
    q2 = -I0 Omega / (4 m2 omega0)          (parametric excitation by I0 eps cos 2 theta)
    q3 = g_c / (2 Omega m2 eps omega0)      (order-1 forcing)
    q4 = g_s / (2 Omega m2 eps omega0)
    sigma -> (omega^2 - 1)/(2 eps omega)     (= sigma to first order)

The mean speed couples in through (19) (rigid losses only) or (26) (plus the dampers' power on
the vibration). Derivation, checks and where the paper's print differs: ``docs/linear_analysis.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal, Sequence

import numpy as np

from ..models.linearized import LinearizedModel


@dataclass(frozen=True)
class SlowFlow:
    """Coefficients of the slow flow (21)–(22) at one speed and mean effective pressure.

    ``sigma`` is the detuning coefficient of (22), ``(omega^2 - 1)/(2 eps omega)``: the paper's
    ``(omega - 1)/eps`` to first order, and exact for the constant-coefficient part of the
    response (it keeps ``omega0 + Omega`` where the first-order form has ``2 Omega``).
    """

    q1: float
    q2: float
    q3: float
    q4: float
    sigma: float

    @property
    def forcing(self) -> complex:
        """``F = q3 - i q4``."""
        return complex(self.q3, -self.q4)

    def rates(self, a: float, gamma: float) -> tuple[float, float]:
        """``(a', gamma')`` of (21)–(22) at frozen detuning."""
        s, c = math.sin(gamma), math.cos(gamma)
        da = self.q1 * a + self.q2 * a * math.sin(2 * gamma) + self.q3 * s - self.q4 * c
        dgamma = self.sigma + self.q2 * math.cos(2 * gamma) + (self.q4 * s + self.q3 * c) / a
        return da, dgamma

    def jacobian(self, a: float, gamma: float) -> np.ndarray:
        """Jacobian of ``(a', gamma')`` w.r.t. ``(a, gamma)`` at fixed mean speed (the paper's stability)."""
        s, c = math.sin(gamma), math.cos(gamma)
        return np.array([
            [self.q1 + self.q2 * math.sin(2 * gamma), 2 * self.q2 * a * math.cos(2 * gamma) + self.q3 * c + self.q4 * s],
            [-(self.q4 * s + self.q3 * c) / a**2, -2 * self.q2 * math.sin(2 * gamma) + (self.q4 * c - self.q3 * s) / a],
        ])

    def jacobian_with_speed(self, a: float, gamma: float, speed: "SpeedEquation") -> np.ndarray:
        """Jacobian of ``(a', gamma', sigma')`` w.r.t. ``(a, gamma, sigma)``: the slow flow with the
        mean-speed equation of (26) (the non-ideal coupling; ``gamma'`` has ``d/d sigma = 1``)."""
        jac = np.zeros((3, 3))
        jac[:2, :2] = self.jacobian(a, gamma)
        jac[1, 2] = 1.0
        jac[2, 0] = 2.0 * a * speed.dsigma_da2
        jac[2, 2] = speed.dsigma_dsigma
        return jac

    def constant_solution(self) -> tuple[float, float]:
        """The constant solution ``(a0, gamma0)`` of (21)–(22) for this forcing and detuning.

        With ``w = a e^{i gamma}`` the equilibrium is linear, ``(sigma + i q1) conj(w) + q2 w + F = 0``,
        so ``w = (A conj(F) - q2 F)/(q2^2 - |A|^2)``, ``A = sigma + i q1``: one solution unless
        ``sigma^2 + q1^2 = q2^2`` (edge of the parametric-instability tongue).
        """
        big_a = complex(self.sigma, self.q1)
        w = (big_a * self.forcing.conjugate() - self.q2 * self.forcing) / (self.q2**2 - abs(big_a) ** 2)
        return abs(w), math.atan2(w.imag, w.real)

    def quartic(self) -> np.ndarray:
        """Coefficients (ascending powers of ``a^2``) of the paper's quartic (Eqs. 23–25).

        (23) and the square of the second relation (24) are linear in ``sin 2 gamma``,
        ``cos 2 gamma`` (25); ``sin^2 + cos^2 = 1`` then gives a quartic in ``a^2``. Squaring (24)
        adds roots: only those passing :meth:`rates` = 0 are constant solutions (one, see
        :meth:`constant_solution`).
        """
        from numpy.polynomial import Polynomial as P

        q1, q2, sg = self.q1, self.q2, self.sigma
        f2 = self.q3**2 + self.q4**2
        u = q1 * self.q3 + sg * self.q4
        v = sg * self.q3 - q1 * self.q4
        s = P([0.0, 1.0])
        b = q1**2 + sg**2 + q2**2
        d = q2**2 - q1**2 - sg**2
        r1 = (f2 - b * s) / (2 * q2)  # s * right side of (23)
        r2 = ((d * s - f2) ** 2 - 2 * (u**2 + v**2) * s) / 4  # s * right side of (24)
        det = q1 * (v**2 - u**2) / 2 - sg * u * v
        n_sin = r1 * (v**2 - u**2) / 2 - sg * r2  # s * det * sin 2 gamma
        n_cos = q1 * r2 - u * v * r1  # s * det * cos 2 gamma
        return (n_sin**2 + n_cos**2 - det**2 * s**2).coef

    def eigenvalues(self, a: float, gamma: float) -> np.ndarray:
        """Eigenvalues of :meth:`jacobian` (in the slow time ``T1``)."""
        return np.linalg.eigvals(self.jacobian(a, gamma))


@dataclass(frozen=True)
class SpeedEquation:
    """The mean-speed equation linearized at a constant solution, in the slow time ``T1``.

    The rigid mode gains energy at the rate ``Omega [M_D mean - (26) losses]``, so
    ``(J1 + J2) Omega' = V_d/(4 pi) (p_eff - p26(Omega, a^2))`` (the change of the vibration's own
    energy is left out: it is slow). In the detuning ``sigma`` of :class:`SlowFlow`:
    ``sigma' = k (p_eff - p26)`` with ``k = V_d/(4 pi (J1 + J2) eps omega0) d sigma/d Omega``.
    """

    dsigma_da2: float  # d sigma' / d(a^2) = -k dp26/d(a^2)
    dsigma_dsigma: float  # d sigma' / d sigma = -k dp26/d sigma at fixed a^2


def speed_equation(model: LinearizedModel, Omega: float, a2: float) -> SpeedEquation:
    """:class:`SpeedEquation` of (26) at mean speed ``Omega`` [rad/s] and ``a^2`` [rad^2]."""
    w0, eps = model.omega0, model.epsilon
    dsigma_domega = (Omega**2 + w0**2) / (2.0 * Omega**2 * w0 * eps)
    k = model.swept_volume / (4.0 * math.pi * (model.J1 + model.J2) * eps * w0) * dsigma_domega
    h = 1e-6 * Omega
    dp_domega = (model.p_eff_with_vibration(Omega + h, a2) - model.p_eff_with_vibration(Omega - h, a2)) / (2.0 * h)
    dp_da2 = model.p_eff_with_vibration(Omega, a2 + 1.0) - model.p_eff_with_vibration(Omega, a2)  # affine in a^2
    return SpeedEquation(dsigma_da2=-k * dp_da2, dsigma_dsigma=-k * dp_domega / dsigma_domega)


def slow_flow(model: LinearizedModel, Omega: float, p_eff: float) -> SlowFlow:
    """The slow-flow coefficients at mean speed ``Omega`` [rad/s] and ``p_eff`` [Pa]."""
    eps, w0, m2 = model.epsilon, model.omega0, model.modal_mass
    g = model.order1_torque(p_eff, Omega)
    scale = 2.0 * Omega * m2 * eps * w0
    return SlowFlow(
        q1=-model.modal_damping(Omega) / (2.0 * m2 * eps * w0),
        q2=-model.I0 * Omega / (4.0 * m2 * w0),
        q3=g.real / scale,
        q4=-g.imag / scale,
        sigma=(Omega**2 - w0**2) / (2.0 * Omega * w0 * eps),
    )


@dataclass(frozen=True)
class ResponsePoint:
    """One constant solution of the slow flow: a periodic motion of the linearized model.

    ``twist_amplitude`` is the order-1 amplitude of ``theta - psi`` [rad], ``(1 + r) a``.
    """

    sigma: float
    omega: float
    mean_speed: float
    p_eff: float
    a: float
    gamma: float
    twist_amplitude: float
    stable: bool
    eigenvalues: tuple[complex, ...]  # 2 (fixed speed, (19)) or 3 (with the speed equation, (26))


def frequency_response(model: LinearizedModel, sigmas: Sequence[float],
                       condition: Literal["19", "26"] = "26") -> list[ResponsePoint]:
    """Constant solutions of the slow flow against the detuning ``sigma``, the mean speed set by (19) or (26).

    (19): ``p_eff`` from the rigid losses at ``Omega = omega0 (1 + eps sigma)``, then the one
    constant solution. (26): ``p_eff`` also pays the dampers' power on the vibration, affine in
    ``a^2``; with the forcing affine in ``p_eff`` the amplitude solves a quadratic in ``a^2`` (0, 1
    or 2 solutions per sigma). Points with ``p_eff < 0`` are dropped. Stability: eigenvalues of
    the slow-flow Jacobian at fixed speed under (19) (the paper's), and of the slow flow with the
    mean-speed equation at fixed ``p_eff`` under (26) (:meth:`SlowFlow.jacobian_with_speed`).
    """
    points = []
    for sigma in sigmas:
        Omega = model.omega0 * (1.0 + model.epsilon * sigma)
        for p_eff in _pressures(model, Omega, condition):
            if p_eff < 0.0:
                continue
            flow = slow_flow(model, Omega, p_eff)
            a, gamma = flow.constant_solution()
            if condition == "26":
                eig = np.linalg.eigvals(flow.jacobian_with_speed(a, gamma, speed_equation(model, Omega, a * a)))
            else:
                eig = flow.eigenvalues(a, gamma)
            points.append(ResponsePoint(
                sigma=float(sigma), omega=Omega / model.omega0, mean_speed=Omega, p_eff=p_eff, a=a, gamma=gamma,
                twist_amplitude=(1.0 + model.ratio) * a, stable=bool(np.all(eig.real < 0.0)),
                eigenvalues=tuple(complex(e) for e in eig),
            ))
    return points


def constant_solutions_at(model: LinearizedModel, p_eff: float, sigmas: Sequence[float]) -> list[ResponsePoint]:
    """The constant solutions under (26) at one ``p_eff`` [Pa], slowest first: the motions that
    coexist there (Sommerfeld effect, paper Fig. 5), stable and unstable.

    The lower root in ``a^2`` of :func:`frequency_response` (the upper one needs a twist of order
    1 rad) is sampled at ``sigmas``; each crossing of ``p_eff`` is refined by bisection to 1e-12.
    """
    def lower(sigma: float) -> ResponsePoint | None:
        points = frequency_response(model, [sigma], "26")
        return min(points, key=lambda q: q.a) if points else None

    samples = [(s, lower(s)) for s in sigmas]
    found = []
    for (s0, q0), (s1, q1) in pairwise(samples):
        if q0 is None or q1 is None or (q0.p_eff - p_eff) * (q1.p_eff - p_eff) >= 0.0:
            continue
        while s1 - s0 > 1e-12:
            mid = 0.5 * (s0 + s1)
            if (lower(mid).p_eff - p_eff) * (q0.p_eff - p_eff) > 0.0:
                s0 = mid
            else:
                s1 = mid
        found.append(lower(0.5 * (s0 + s1)))
    return found


def zero_order_solution(model: LinearizedModel, point: ResponsePoint, t) -> tuple[np.ndarray, np.ndarray]:
    """The periodic motion of a constant solution at times ``t`` [s]: ``x`` [rad] and ``x'`` [rad/s],
    shape (2, m), with ``theta = Omega t + x1``, ``psi = Omega t + x2``.

    The zero-order solution (Eq. 18 with ``a, gamma`` constant): the mean twist
    (:meth:`LinearizedModel.static_twist`) and the shaft mode ``a cos(Omega t - gamma)`` along
    ``(1, -r)``, plus the inertia-forced ``Im(X e^{2 i Omega t})`` (damped,
    :meth:`LinearizedModel.inertia_response`); ``t = 0`` is the firing TDC.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = point.mean_speed
    shape = np.array([1.0, -model.ratio])
    u = model.static_twist(w) / (1.0 + model.ratio) + point.a * np.cos(w * t - point.gamma)
    du = -point.a * w * np.sin(w * t - point.gamma)
    forced = np.outer(model.inertia_response(w), np.exp(2j * w * t))
    return forced.imag + np.outer(shape, u), (2j * w * forced).imag + np.outer(shape, du)


def _pressures(model: LinearizedModel, Omega: float, condition: str) -> list[float]:
    """p_eff [Pa] of the constant solutions at speed ``Omega``."""
    if condition == "19":
        return [model.p_eff_rigid(Omega)]
    if condition != "26":
        raise ValueError(f"condition: '19' or '26', got {condition!r}")
    # (26): p = p0 + p1 a^2; forcing F = F(p) affine; w = (A conj F - q2 F)/D; |w|^2 = a^2
    p0 = model.p_eff_with_vibration(Omega, 0.0)
    p1 = model.p_eff_with_vibration(Omega, 1.0) - p0
    f_at = lambda p: slow_flow(model, Omega, p).forcing  # noqa: E731
    flow = slow_flow(model, Omega, p0)
    f0 = f_at(p0)
    f1 = f_at(p0 + p1) - f0
    big_a = complex(flow.sigma, flow.q1)
    d = flow.q2**2 - abs(big_a) ** 2
    h0 = big_a * f0.conjugate() - flow.q2 * f0
    h1 = big_a * f1.conjugate() - flow.q2 * f1
    roots = np.roots([abs(h1) ** 2, 2.0 * (h0 * h1.conjugate()).real - d**2, abs(h0) ** 2])
    return [p0 + p1 * s for s in sorted(r.real for r in roots if abs(r.imag) <= 1e-12 * max(1.0, abs(r)) and r.real >= 0.0)]
