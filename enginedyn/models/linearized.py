"""The linearized two-degree-of-freedom model (paper Eq. 14) and its constant-coefficient form.

The 2-DOF flexible model (Eqs. 4, 5; one throw ``theta`` on the shaft ``k0``, the load ``psi``)
with ``I_E ~ I0 (1 - eps cos 2 theta)`` is linearized about the rigid rotation
``theta = psi = Omega t``: ``theta = Omega t + x1``, ``psi = Omega t + x2``, ``x`` small. With
``J1 = I0 + I_V``, ``J2 = I_L`` and ``E = eps I0``::

    J1 x1'' + c0 (x1' - x2') + c_d x1' + k0 (x1 - x2) = M_D(Omega t) - c_d Omega
        - E Omega^2 sin 2 Omega t                                   (inertia torque, Eq. 14 f0)
        + E [cos 2 Omega t x1'' - 2 Omega sin 2 Omega t x1' - 2 Omega^2 cos 2 Omega t x1]
        + 1/2 I_1 Omega^2 sin Omega t + 3/2 I_3 Omega^2 sin 3 Omega t   (odd orders of the exact I_E)
    J2 x2'' + c0 (x2' - x1') + (c_L + M_R'(Omega)) x2' + k0 (x2 - x1) = -M_R(Omega) - c_L Omega

``I_1``, ``I_3`` are the ``cos alpha``, ``cos 3 alpha`` Fourier coefficients of the exact ``I_E``
(``+-eps lambda I0`` to first order in ``lambda``: the paper's ``lambda`` term of ``f_11``); the
frequency domain keeps the resonant order 1, the time-domain Eq. (14)
(:mod:`enginedyn.analysis.linear_transient`) both. The gas torque is
taken on the rigid rotation, ``M_D(Omega t)``. Derivation and orderings: ``docs/linear_analysis.md``.

The **constant-coefficient model** (Fig. 4 curve 3) sets ``I_E = I0``: no inertia torque, no
parametric terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..config import Config
from ..errors import ModelError
from ..physics.cycle import CYCLE, Cylinder, cylinder_of
from ..physics.energy import EnergyBalance
from .base import EngineModel, model_and_parameters

#: Gauss–Legendre nodes per stroke for the Fourier integrals of M_D (smooth inside each stroke).
_NODES_PER_STROKE = 48


@dataclass(frozen=True)
class LinearizedModel:
    """Constants of the linearized 2-DOF model, SI units.

    Attributes
    ----------
    I0, epsilon
        Mean throw inertia [kg m^2] and inertia variation (Sec. 4): ``I_E ~ I0 (1 - eps cos 2 alpha)``.
    J1, J2
        Throw inertia ``I0 + I_V`` and load inertia ``I_L`` [kg m^2].
    I1, I3
        ``cos alpha`` and ``cos 3 alpha`` Fourier coefficients of the exact ``I_E`` [kg m^2].
    k0, c0
        Shaft stiffness [N m/rad] and damping [N m s/rad].
    c_d, c_L
        Absolute damping at the throw and at the load [N m s/rad].
    beta0, gamma0, delta0
        Resisting torque ``M_R = beta0 + gamma0 w + delta0 w|w|``.
    swept_volume
        ``V_d`` [m^3]; the mean driving torque is ``p_eff V_d / (4 pi)``.
    gas0, gas1
        Order-1 gas torque ``M_D ~ Re(G e^{i theta})`` with ``G = gas0 + gas1 p_eff`` [N m, N m/Pa]
        (``G = g_c - i g_s`` for ``g_c cos theta + g_s sin theta``; affine in p_eff because the
        motored compression and expansion do not depend on it).
    cylinder
        Bore, crank and cycle data: the whole ``M_D(Omega t)`` of the time-domain model
        (:mod:`enginedyn.analysis.linear_transient`).
    """

    I0: float
    epsilon: float
    J1: float
    J2: float
    I1: float
    I3: float
    k0: float
    c0: float
    c_d: float
    c_L: float
    beta0: float
    gamma0: float
    delta0: float
    swept_volume: float
    gas0: complex
    gas1: complex
    cylinder: Cylinder
    config_name: str = ""

    # --- modal quantities --------------------------------------------------------------------
    @property
    def omega0(self) -> float:
        """Natural frequency of the shaft mode ``sqrt(k0 (J1 + J2)/(J1 J2))`` [rad/s]."""
        return math.sqrt(self.k0 * (self.J1 + self.J2) / (self.J1 * self.J2))

    @property
    def ratio(self) -> float:
        """``r = J1/J2``: in the shaft mode ``x1 = u``, ``x2 = -r u``, the twist is ``(1 + r) u``."""
        return self.J1 / self.J2

    @property
    def modal_mass(self) -> float:
        """Mass of the shaft mode with shape ``(1, -r)``: ``J1 (1 + r)`` [kg m^2]."""
        return self.J1 * (1.0 + self.ratio)

    def damping_matrix(self, Omega: float) -> np.ndarray:
        """Damping of ``x`` [N m s/rad], 2 x 2; the load's includes ``M_R'(Omega) = gamma0 + 2 delta0 Omega``."""
        c0 = self.c0
        return np.array([[c0 + self.c_d, -c0], [-c0, c0 + self.c_L + self.gamma0 + 2.0 * self.delta0 * Omega]])

    def modal_damping(self, Omega):
        """``c22 = phi^T C phi = c0 (1 + r)^2 + c_d + r^2 (c_L + M_R'(Omega))`` of the shaft mode
        ``phi = (1, -r)`` [N m s/rad] (float or CasADi expression)."""
        r = self.ratio
        return self.c0 * (1.0 + r) ** 2 + self.c_d + r**2 * (self.c_L + self.gamma0 + 2.0 * self.delta0 * Omega)

    def vibration_damping(self, Omega):
        """Power coefficient ``c_P`` of the shaft mode ``u`` along ``(1, -r)`` [N m s/rad]: its dampers
        take ``c_P u'^2``, the load's with ``M_R,w = gamma0 + 3 delta0 Omega`` (see :meth:`oscillation_power`)."""
        r = self.ratio
        return self.c0 * (1.0 + r) ** 2 + self.c_d + r**2 * (self.c_L + self.gamma0 + 3.0 * self.delta0 * abs(Omega))

    # --- forcing and losses ----------------------------------------------------------------
    def energy_balance(self, p_eff: float = 0.0) -> EnergyBalance:
        """The mean torques of Eq. (19) at ``p_eff`` [Pa], absolute dampers and load together."""
        return EnergyBalance(p_eff=p_eff, swept_volume=self.swept_volume, misfire=np.zeros(1), constant=self.beta0,
                             linear=self.gamma0 + self.c_L + self.c_d, quadratic=self.delta0)

    def mean_torque(self, p_eff: float) -> float:
        """Cycle-mean driving torque ``p_eff V_d / (4 pi)`` [N m]."""
        return self.energy_balance(p_eff).drive

    def order1_torque(self, p_eff: float, Omega: float, inertia: bool = True) -> complex:
        """Complex amplitude ``G`` of the order-1 torque on the throw, ``Re(G e^{i Omega t})`` [N m].

        Gas torque plus, with ``inertia``, the odd-order inertia torque ``1/2 I_1 Omega^2 sin Omega t``.
        """
        g = self.gas0 + self.gas1 * p_eff
        return g - 0.5j * self.I1 * Omega**2 if inertia else g

    def rigid_losses(self, Omega: float) -> float:
        """Torque of the absolute dampers and the load at the rigid rotation [N m]."""
        return self.energy_balance().resisting(Omega)

    def inertia_response(self, Omega: float, damped: bool = True) -> np.ndarray:
        """Complex amplitudes ``X`` [rad] of ``x = Im(X e^{2 i Omega t})`` forced by ``-E Omega^2 sin 2 Omega t``.

        Undamped (``damped=False``) this is the zero-order solution of the paper's Eq. (18): the
        rigid part ``E/(4 (J1 + J2))`` and the shaft mode's ``1/(4 omega^2 - 1)``, singular at
        omega = 1/2. The damped response (default) is finite there; (26) uses it.
        """
        e = self.epsilon * self.I0
        w = 2.0 * Omega
        k = self.k0 * np.array([[1.0, -1.0], [-1.0, 1.0]]) - w**2 * np.diag([self.J1, self.J2])
        if damped:
            k = k + 1j * w * self.damping_matrix(Omega)
        return np.linalg.solve(k.astype(complex), np.array([-e * Omega**2, 0.0], dtype=complex))

    def oscillation_power(self, Omega: float, a2: float) -> float:
        """Mean power of the dampers on the vibration, ``<c0 q'^2> + <c_d x1'^2> + <(c_L + M_R,w) x2'^2>`` [W].

        Evaluated on the zero-order solution: the inertia-forced ``Im(X e^{2 i Omega t})`` (damped,
        see :meth:`inertia_response`) and the shaft mode ``a cos(Omega t - gamma) (1, -r)`` with
        ``a2 = a^2`` [rad^2]; the two are orthogonal.
        ``M_R,w = gamma0 + 3 delta0 Omega`` is the slope of the mean power ``<M_R(psi') psi'>``.
        """
        x = self.inertia_response(Omega)
        load = self.c_L + self.gamma0 + 3.0 * self.delta0 * abs(Omega)
        forced = self.c0 * abs(x[0] - x[1]) ** 2 + self.c_d * abs(x[0]) ** 2 + load * abs(x[1]) ** 2
        return 2.0 * Omega**2 * forced + 0.5 * Omega**2 * a2 * self.vibration_damping(Omega)

    def static_twist(self, Omega: float) -> float:
        """Mean twist ``theta - psi`` of a steady state at mean speed ``Omega``: the load's mean
        torque ``M_R(Omega) + c_L Omega`` over ``k0`` [rad]."""
        return (self.rigid_losses(Omega) - self.c_d * Omega) / self.k0

    def rho_hat(self, p_eff: float) -> float:
        """The paper's pressure parameter ``rho_hat = rho f_s1`` (Figs. 4b, 5): twice the mean
        driving torque over ``eps^2 I0 omega0^2``, the torque scale of Eq. (14) in ``tau = omega0 t``
        and ``phi = x/eps`` (our reading of a garbled print, docs/linear_analysis.md §10)."""
        return 2.0 * self.mean_torque(p_eff) / (self.epsilon**2 * self.I0 * self.omega0**2)

    def p_eff_rigid(self, Omega: float) -> float:
        """Mean-speed condition (19): p_eff whose mean torque meets the rigid-rotation losses [Pa]."""
        return self.rigid_losses(Omega) * CYCLE / self.swept_volume

    def p_eff_with_vibration(self, Omega: float, a2: float) -> float:
        """Mean-speed condition (26): (19) plus the dampers' power on the vibration, ``P / Omega`` [Pa]."""
        return (self.rigid_losses(Omega) + self.oscillation_power(Omega, a2) / Omega) * CYCLE / self.swept_volume

    # --- constant-coefficient model ----------------------------------------------------------
    def constant_coefficient_twist(self, Omega: float, p_eff: float) -> float:
        """Order-1 twist amplitude ``|theta - psi|`` of the constant-coefficient model (``I_E = I0``) [rad].

        Exact for that linear model: ``(K - Omega^2 M + i Omega C) X = (G, 0)`` with the order-1
        gas torque ``G`` only.
        """
        m = np.diag([self.J1, self.J2])
        k = self.k0 * np.array([[1.0, -1.0], [-1.0, 1.0]])
        x = np.linalg.solve(k - Omega**2 * m + 1j * Omega * self.damping_matrix(Omega),
                            np.array([self.order1_torque(p_eff, Omega, inertia=False), 0.0]))
        return float(abs(x[0] - x[1]))

    def dimensionless(self) -> dict[str, float]:
        """The paper's dimensionless groups (Sec. 4)."""
        return {
            "epsilon": self.epsilon,
            "J_L": self.J2 / self.I0,
            "nu0": self.J2 / (self.J1 + self.J2),
            "zeta0": self.c0 / (2.0 * math.sqrt(self.k0 * self.I0)),
            "omega0": self.omega0,
            "I1_over_epsilon_I0": self.I1 / (self.epsilon * self.I0),
        }


def linearize(config: Config | EngineModel, *, parameters: Mapping[str, float] | None = None) -> LinearizedModel:
    """The linearized model of a 2-DOF config (``model: flexible``, one cylinder).

    Parameters
    ----------
    config : Config or EngineModel
        A validated 2-DOF config or its built model (the values of its parameter vector).
    parameters : dict, optional
        ``{dotted key: value}`` replacing entries of the parameter vector (SI; no rebuild), e.g.
        ``{"crankshaft.output_stiffness": 2e5}``.

    Returns
    -------
    LinearizedModel
        Its constants in SI units.

    Raises
    ------
    ModelError
        If the config is not the 2-DOF flexible model.
    """
    model, p = model_and_parameters(config, parameters)
    if model.kind != "flexible" or model.cylinders != 1:
        raise ModelError(f"linearize: the linearized model (Eq. 14) is the 2-DOF model: needs model: flexible with "
                         f"one cylinder, got model {model.kind!r} with {model.cylinders} cylinders")
    derived = model.derived(p)
    e = model.section("engine", p)
    cylinder = cylinder_of(lambda key: getattr(e, key))
    gas0, gas1 = _order1_gas_torque(cylinder)
    return LinearizedModel(
        I0=derived["mean_inertia"],
        epsilon=derived["inertia_variation"],
        J1=derived["mean_inertia"] + e.valvetrain_inertia,
        J2=derived["load_inertia"],
        I1=_inertia_cos(e, 1),
        I3=_inertia_cos(e, 3),
        k0=model.section("crankshaft", p).output_stiffness,
        c0=derived["output_damping"],
        c_d=e.cylinder_damping,
        c_L=model.section("load", p).damping,
        beta0=derived["load_constant"],
        gamma0=derived["load_linear"],
        delta0=derived["load_quadratic"],
        swept_volume=derived["swept_volume"],
        gas0=gas0,
        gas1=gas1,
        cylinder=cylinder,
        config_name=model.config.name,
    )


def _order1_gas_torque(cyl: Cylinder) -> tuple[complex, complex]:
    """``(G(0), dG/dp_eff)`` of the order-1 gas torque, by Gauss–Legendre quadrature on each stroke."""
    import casadi as ca

    from ..physics import cycle

    beta, p = ca.SX.sym("beta"), ca.SX.sym("p_eff")
    torque = ca.Function("M_D", [beta, p], [cycle.driving_torque(beta, p, cyl)])
    x, w = np.polynomial.legendre.leggauss(_NODES_PER_STROKE)
    nodes = np.concatenate([(x + 1.0 + 2.0 * k) * math.pi / 2.0 for k in range(4)])
    weights = np.tile(w * math.pi / 2.0, 4)
    kernel = weights * np.exp(-1j * nodes) / (2.0 * math.pi)  # G = (1/2pi) int_0^4pi M_D e^{-i theta}
    g0 = complex(kernel @ np.asarray(torque(nodes, 0.0)).ravel())
    g1 = complex(kernel @ np.asarray(torque(nodes, 1.0e5)).ravel()) - g0
    return g0, g1 / 1.0e5


def _inertia_cos(engine, n: int) -> float:
    """``cos n alpha`` Fourier coefficient of the exact ``I_E`` [kg m^2] of an ``engine`` section (trapezoid: spectral here)."""
    from ..physics.kinematics import sampled_inertia

    grid = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
    return float(2.0 * np.mean(sampled_inertia(engine, grid) * np.cos(n * grid)))
