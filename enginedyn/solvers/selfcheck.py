"""Checks of a converged steady state that do not trust the solver's report (docs/reliability.md).

From the orbit as reported (mesh and node values) alone:

* the collocation equations, formed again from the Gauss–Legendre derivative matrix and the
  orbit ODE at every Gauss point (not IPOPT's constraint values), scaled as the solver scales
  them, and the continuity of the polynomials at the mesh points;
* the cycle energy balance: over one period the kinetic and the spring energy return to their
  start, so the indicated work of the gas torques equals the work taken by the load plus the
  energy dissipated by the dampers (:class:`~enginedyn.physics.energy.CycleWork`), each
  integral by Gauss quadrature on the collocation polynomials.

Its tolerance follows from the collocation accuracy. Between the collocation points the
polynomials do not satisfy the equations of motion ``M(q) v' = f(q, v)`` exactly; the power of
that defect, ``sum_i v_i (M_i v_i' - f_i)``, is what an orbit of the discretized equations may
miss the balance by, so the balance is held to the integral of its magnitude over the cycle
(relative to the indicated work), plus the rounding of the integrals over the kinks of the gas
torque.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..physics.energy import CycleWork
from .collocation import GaussLegendre

RESIDUAL_FACTOR = 1e3  # the re-evaluated residual may exceed the solver's floor by this (rounding)
ENERGY_FACTOR = 1.0  # the balance may miss by this multiple of the work of the defect (relative)
ENERGY_FLOOR = 1e-8  # quadrature over the kinks of the gas torque, relative to the indicated work
QUADRATURE_POINTS = 12  # Gauss points per interval of the work integrals


@dataclass(frozen=True)
class OrbitCheck:
    """The self-check of one orbit: each measure with the limit it is held to."""

    residual: float  # max |collocation or continuity residual|, re-evaluated (scaled as the solver's)
    residual_limit: float
    defect: float  # work of the defect of the equations of motion over the cycle, relative to the indicated work
    work: CycleWork
    energy_limit: float  # allowed |work.closure|

    @property
    def passed(self) -> bool:
        return self.residual <= self.residual_limit and abs(self.work.closure) <= self.energy_limit

    @property
    def reason(self) -> str:
        """Why the check fails (empty when it passes)."""
        reasons = []
        if not self.residual <= self.residual_limit:
            reasons.append(f"collocation residual {self.residual:.3g} re-evaluated from the orbit exceeds "
                           f"{self.residual_limit:.3g}")
        if not abs(self.work.closure) <= self.energy_limit:
            reasons.append(f"cycle energy balance misses by {self.work.closure:.3g} of the indicated work "
                           f"(allowed {self.energy_limit:.3g})")
        return "; ".join(reasons)

    def summary(self) -> dict:
        """The JSON entry ``self_check`` of a steady result."""
        return {"passed": self.passed, "residual": self.residual, "residual_limit": self.residual_limit,
                "defect": self.defect, "energy_closure": self.work.closure, "energy_limit": self.energy_limit,
                "indicated_work_j": self.work.indicated, "load_work_j": self.work.load,
                "dissipated_j": self.work.dissipated, "reason": self.reason}


@lru_cache(maxsize=64)
def _mapped(function: ca.Function, n: int) -> ca.Function:
    """``function`` mapped over ``n`` columns, built once per function and size."""
    return function.map(n)


def _evaluate_ode(ode: ca.Function, s: np.ndarray, ref: np.ndarray, y: np.ndarray, p: np.ndarray) -> np.ndarray:
    """dy/ds of the orbit ODE at the angles ``s`` (m,) and states ``y`` (m, ny): (m, ny)."""
    m = s.size
    dy, _ = _mapped(ode, m)(s[None, :], np.repeat(ref[:, None], m, axis=1), (y - ref).T,
                                np.repeat(np.asarray(p, float)[:, None], m, axis=1))
    return np.asarray(dy).T


def check_orbit(model, solver, orbit) -> OrbitCheck:
    """The self-check of ``orbit`` (a :class:`~enginedyn.results.PeriodicOrbit` of ``model``,
    solved with ``solver``, a :class:`~.periodic.SteadySolver`)."""
    from .periodic import compiled_orbit_ode

    ode = compiled_orbit_ode(model.functions).ode
    scheme = GaussLegendre(int(orbit.degree))
    values = np.asarray(orbit.node_values, dtype=float)  # (K, d + 1, ny)
    mesh = np.asarray(orbit.mesh, dtype=float)
    p = np.array([orbit.parameters[name] for name in model.parameter_names])
    k_n, width, ny = values.shape
    h = np.diff(mesh)
    h_nom = solver.colloc.nominal_width
    scale, ref = solver.scaling(values.reshape(-1, ny))
    # collocation: (sum_j C_jr Y_kj - h f(s_kr, Y_kr)) / (scale h_nom) at the Gauss points
    s_gauss = (mesh[:-1, None] + h[:, None] * scheme.points[None, :]).ravel()
    y_gauss = values[:, 1:, :].reshape(-1, ny)
    slope = np.einsum("kjn,jr->krn", values, scheme.derivative)  # dY/dtau at the Gauss points
    f = _evaluate_ode(ode, s_gauss, ref, y_gauss, p).reshape(k_n, width - 1, ny)
    colloc = (slope - h[:, None, None] * f) / (scale * h_nom)
    ends = np.einsum("kjn,j->kn", values, scheme.end)
    continuity = (np.roll(values[:, 0, :], -1, axis=0) - ends) / scale
    residual = float(max(np.max(np.abs(colloc)), np.max(np.abs(continuity))))
    work, defect = cycle_work(model, scheme, values, mesh, p)
    return OrbitCheck(residual=residual, residual_limit=RESIDUAL_FACTOR * solver.residual_floor, defect=defect,
                      work=work, energy_limit=ENERGY_FACTOR * defect + ENERGY_FLOOR)


def cycle_work(model, scheme: GaussLegendre, values: np.ndarray, mesh: np.ndarray, p: np.ndarray
               ) -> tuple[CycleWork, float]:
    """Indicated work, load work and dissipation [J] over one cycle of the orbit with node values
    ``values`` (K, d + 1, ny) on ``mesh``, by Gauss quadrature on its polynomials (angle ``s`` of
    the load; ``dt = ds / omega_L``); and the work of the magnitude of the defect power
    ``|sum_i v_i (M_i dv_i/dt - f_i)|``, relative to the indicated work."""
    from .periodic import full_states

    x, wq = np.polynomial.legendre.leggauss(QUADRATURE_POINTS)
    tau, wq = (x + 1) / 2, wq / 2
    h = np.diff(mesh)
    s = (mesh[:-1, None] + h[:, None] * tau[None, :]).ravel()
    weights = (h[:, None] * wq[None, :]).ravel()
    ny = values.shape[-1]
    y = np.einsum("kjn,jm->kmn", values, scheme.interpolation(tau)).reshape(-1, ny)
    dy = (np.einsum("kjn,jm->kmn", values, scheme.interpolation(tau, derivative=1)) / h[:, None, None]).reshape(-1, ny)
    states = full_states(model, s, y)
    out = model.evaluate_outputs(states, p)
    n = model.cylinders
    omega_l = y[:, -1]
    c_d, c_l = model.value("engine.cylinder_damping", p), model.value("load.damping", p)
    if model.kind == "rigid":
        drive = out["driving_torque"]
        loss = (c_l + n * c_d) * omega_l
        speeds, d_speeds = y, dy
    else:
        omega = y[:, n:2 * n]
        derived = model.derived(p)
        c0, c1 = derived["output_damping"], derived["throw_damping"]
        drive = np.sum(np.column_stack([out[f"driving_torque_{j + 1}"] for j in range(n)]) * omega, axis=1) / omega_l
        power = c_d * np.sum(omega**2, axis=1) + c_l * omega_l**2 + c0 * (omega[:, -1] - omega_l) ** 2
        if n > 1:
            power = power + c1 * np.sum(np.diff(omega, axis=1) ** 2, axis=1)
        loss = power / omega_l
        speeds, d_speeds = y[:, n:], dy[:, n:]
    mass, force = (np.asarray(_mapped(f, s.size)(states, np.repeat(p[:, None], s.size, axis=1))).T
                   for f in (model.functions.mass, model.functions.force))
    defect_power = np.sum(speeds * (mass * d_speeds * omega_l[:, None] - force), axis=1)  # [W]
    work = CycleWork(indicated=float(weights @ drive), load=float(weights @ out["resisting_torque"]),
                     dissipated=float(weights @ loss))
    return work, float(weights @ (np.abs(defect_power) / omega_l)) / abs(work.indicated)
