"""Checks of a converged steady state (a steady result, a branch point, a map point) that do not
trust the solver's report (docs/reliability.md).

From the orbit as reported (mesh and node values) alone:

* the collocation equations, formed again from the Gauss–Legendre derivative matrix and the
  orbit ODE at every Gauss point (not IPOPT's constraint values), scaled as the solver scales
  them, and the continuity of the polynomials at the mesh points;
* the cycle energy balance: over one period the kinetic and the spring energy return to their
  start, so the indicated work of the gas torques equals the work taken by the load plus the
  energy dissipated by the dampers (:class:`~enginedyn.physics.energy.CycleWork`), each
  integral by Gauss quadrature on the collocation polynomials.

Its tolerance follows from the collocation accuracy. Between the collocation points the
polynomials do not satisfy the equations of motion ``M(q) v' = f(q, v)`` exactly; the work of
the magnitude of that defect's power, ``D = int |sum_i v_i (M_i v_i' - f_i)| dt`` relative to the
indicated work, is of the order ``h^d`` of the interval width ``h`` (the pointwise accuracy of
degree-``d`` polynomials), while the error of the cycle integrals of a Gauss collocation orbit
is of order ``h^2d`` (the order at the mesh points, :mod:`.collocation`), that is of the order
of ``D^2``. The balance is held to ``ENERGY_FACTOR D^2`` plus what the re-evaluated residual
``r`` may leave (at most its limit): ``r`` is relative to the speed, so each speed's slope may
be off by ``r v``, and the energy over the cycle ``4 pi`` by ``int M v (r v) ds <= 8 pi r``
times the largest kinetic energy. On three bundled configs at 16-128 intervals the closure is
0.002-1.3 times ``D^2`` (docs/reliability.md).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..physics.energy import CycleWork
from .collocation import BufferedCall, GaussLegendre

RESIDUAL_FACTOR = 1e3  # the re-evaluated residual may exceed the solver's floor by this (rounding)
ENERGY_FACTOR = 10.0  # the balance may miss by this multiple of the squared work of the defect (relative)
QUADRATURE_POINTS = 6  # Gauss points per interval of the work integrals (the closure to 2e-13 of 20 points)


@dataclass(frozen=True)
class OrbitCheck:
    """The self-check of one orbit: each measure with the limit it is held to."""

    residual: float  # max |collocation or continuity residual|, re-evaluated (scaled as the solver's)
    residual_limit: float
    defect: float  # work of |defect power| of the equations of motion over the cycle, relative to the indicated work
    kinetic: float  # largest kinetic energy over the cycle, relative to the indicated work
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
                "defect": self.defect, "kinetic_energy": self.kinetic, "energy_closure": self.work.closure, "energy_limit": self.energy_limit,
                "indicated_work_j": self.work.indicated, "load_work_j": self.work.load,
                "dissipated_j": self.work.dissipated, "reason": self.reason}


_CALLS = threading.local()  # per thread: the buffers of the mapped functions


def _mapped(function: ca.Function, n: int, *args: np.ndarray) -> np.ndarray:
    """``function`` of one interval mapped over ``n`` intervals, every argument its ``n``
    intervals' columns side by side (as NumPy arrays in column-major order); the first output
    returned as (n m, rows) for its (rows, m) of each interval. The mapped function and its
    buffers are built once per function, size and thread."""
    calls = getattr(_CALLS, "cache", None)
    if calls is None:
        calls = _CALLS.cache = {}
    key = (function.__hash__(), function.name(), n)
    call = calls.get(key)
    if call is None:
        if len(calls) >= 64:
            calls.pop(next(iter(calls)))
        call = calls[key] = (function, BufferedCall(function.map(n, "serial")))
    out = call[1](*(np.asarray(a, dtype=float).ravel(order="F") for a in args))[0]
    return out.reshape(-1, function.size1_out(0))


@lru_cache(maxsize=32)
def _interval_ode(ode: ca.Function, points: int) -> ca.Function:
    """(s (m,), y_ref (ny,), y_dev (ny, m), p) -> dy/ds (ny, m) of the orbit ODE at the ``m =
    points`` angles of one interval, their common subexpressions shared (all that depends on p
    alone: half the instructions of the rigid ODE)."""
    ny, n_p = ode.size1_in(1), ode.size1_in(3)
    s, y_ref, y_dev, p = ca.SX.sym("s", points), ca.SX.sym("y_ref", ny), ca.SX.sym("y_dev", ny, points), ca.SX.sym("p", n_p)
    f = ca.horzcat(*(ode(s[r], y_ref, y_dev[:, r], p)[0] for r in range(points)))
    return ca.Function("interval_ode", [s, y_ref, y_dev, p], [f], ["s", "y_ref", "y_dev", "p"], ["dy"], {"cse": True})


@lru_cache(maxsize=32)
def _balance_terms(functions, points: int) -> ca.Function:
    """(x (nx, m), p) -> (driving torques, resisting torque, diagonal of M, f) (rows, m) of one
    model structure at the ``m = points`` states of one interval: the model's outputs, mass and
    force as one graph, its common subexpressions shared."""
    x, p = functions.x, functions.p
    out = functions.outputs(x=x, p=p)
    n = functions.structure.cylinders
    drive = [out["driving_torque"]] if functions.structure.model == "rigid" else \
        [out[f"driving_torque_{j + 1}"] for j in range(n)]
    one = ca.Function("balance_terms", [x, p], [ca.vertcat(*drive, out["resisting_torque"], functions.mass(x, p),
                                                           functions.force(x, p))])
    xs = ca.SX.sym("x", x.size1(), points)
    terms = ca.horzcat(*(one(xs[:, r], p) for r in range(points)))
    return ca.Function("interval_balance_terms", [xs, p], [terms], ["x", "p"], ["terms"], {"cse": True})


@lru_cache(maxsize=16)
def _quadrature(scheme: GaussLegendre) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(tau, weights, L, dL/dtau)`` of the :data:`QUADRATURE_POINTS`-point Gauss rule on [0, 1]
    and the collocation basis of ``scheme`` at its points."""
    x, w = np.polynomial.legendre.leggauss(QUADRATURE_POINTS)
    tau = (x + 1) / 2
    return tau, w / 2, scheme.interpolation(tau), scheme.interpolation(tau, derivative=1)


def check_orbit(model, solver, orbit) -> OrbitCheck:
    """The self-check of ``orbit`` (a :class:`~enginedyn.results.PeriodicOrbit` of ``model``,
    solved with ``solver``, a :class:`~.periodic.SteadySolver`)."""
    p = np.array([orbit.parameters[name] for name in model.parameter_names])
    return check_nodes(model, solver, np.asarray(orbit.mesh, dtype=float), np.asarray(orbit.node_values, dtype=float),
                       int(orbit.degree), p)


def check_nodes(model, solver, mesh: np.ndarray, values: np.ndarray, degree: int, p: np.ndarray) -> OrbitCheck:
    """The self-check of the orbit of ``model`` with node values ``values`` (K, d + 1, ny) of
    degree ``degree`` on ``mesh`` (K + 1,) [rad] at the parameters ``p``, solved with ``solver``
    (a :class:`~.periodic.SteadySolver`)."""
    return check_stack(model, solver, np.asarray(mesh, dtype=float)[None], np.asarray(values, dtype=float)[None],
                       degree, np.asarray(p, dtype=float)[None])[0]


def check_stack(model, solver, meshes: np.ndarray, values: np.ndarray, degree: int, ps: np.ndarray) -> list[OrbitCheck]:
    """The self-checks of P orbits of ``model`` at once, each as :func:`check_nodes` checks one:
    node values ``values`` (P, K, d + 1, ny) of degree ``degree`` on ``meshes`` (P, K + 1) [rad]
    at the parameters ``ps`` (P, n_p) (the states of a map's row: one mapped evaluation each of
    the orbit ODE and of the energy terms for all of them)."""
    from .periodic import compiled_orbit_ode

    ode = compiled_orbit_ode(model.functions).ode
    scheme = solver.colloc.scheme if solver.colloc.degree == degree else GaussLegendre(degree)
    n_o, k_n, width, ny = values.shape
    h = np.diff(meshes, axis=1)  # (P, K)
    h_nom = solver.colloc.nominal_width
    scale, ref = map(np.array, zip(*(solver.scaling(v.reshape(-1, ny)) for v in values)))  # (P, ny) each
    # collocation: (sum_j C_jr Y_kj - h f(s_kr, Y_kr)) / (scale h_nom) at the Gauss points
    s_gauss = (meshes[:, :-1, None] + h[:, :, None] * scheme.points).ravel()
    deviation = values[:, :, 1:, :] - ref[:, None, None, :]
    slope = np.einsum("okjn,jr->okrn", values, scheme.derivative)  # dY/dtau at the Gauss points
    f = _mapped(_interval_ode(ode, width - 1), n_o * k_n, s_gauss, np.repeat(ref, k_n, axis=0).T,
                deviation.reshape(-1, ny).T, np.repeat(ps, k_n, axis=0).T).reshape(n_o, k_n, width - 1, ny)
    colloc = (slope - h[:, :, None, None] * f) / (scale[:, None, None, :] * h_nom)
    ends = np.einsum("okjn,j->okn", values, scheme.end)
    continuity = (np.roll(values[:, :, 0, :], -1, axis=1) - ends) / scale[:, None, :]
    residuals = np.maximum(np.abs(colloc).max(axis=(1, 2, 3)), np.abs(continuity).max(axis=(1, 2)))
    residual_limit = RESIDUAL_FACTOR * solver.residual_floor
    checks = []
    for mesh, residual, (work, defect, kinetic) in zip(meshes, residuals, cycle_works(model, scheme, values, meshes, ps)):
        residual = float(residual)
        checks.append(OrbitCheck(residual=residual, residual_limit=residual_limit, defect=defect, kinetic=kinetic, work=work,
                                 energy_limit=ENERGY_FACTOR * defect**2
                                 + 2 * (mesh[-1] - mesh[0]) * min(residual, residual_limit) * kinetic))
    return checks


def cycle_work(model, scheme: GaussLegendre, values: np.ndarray, mesh: np.ndarray, p: np.ndarray
               ) -> tuple[CycleWork, float, float]:
    """Indicated work, load work and dissipation [J] over one cycle of the orbit with node values
    ``values`` (K, d + 1, ny) on ``mesh``, by Gauss quadrature on its polynomials (angle ``s`` of
    the load; ``dt = ds / omega_L``); the work of the magnitude of the defect power
    ``|sum_i v_i (M_i dv_i/dt - f_i)|`` and the largest kinetic energy ``sum_i M_i v_i^2 / 2``,
    both relative to the indicated work."""
    return cycle_works(model, scheme, np.asarray(values, dtype=float)[None], np.asarray(mesh, dtype=float)[None],
                       np.asarray(p, dtype=float)[None])[0]


def cycle_works(model, scheme: GaussLegendre, values: np.ndarray, meshes: np.ndarray, ps: np.ndarray
                ) -> list[tuple[CycleWork, float, float]]:
    """:func:`cycle_work` of P orbits at once: ``values`` (P, K, d + 1, ny), ``meshes`` (P, K + 1),
    ``ps`` (P, n_p); one mapped evaluation of the energy terms for all."""
    from .periodic import full_states

    tau, wq, basis, d_basis = _quadrature(scheme)
    n_o, k_n, _, ny = values.shape
    h = np.diff(meshes, axis=1)  # (P, K)
    s = (meshes[:, :-1, None] + h[:, :, None] * tau).reshape(n_o, -1)  # (P, K m)
    weights = (h[:, :, None] * wq).reshape(n_o, -1)
    y = np.einsum("okjn,jm->okmn", values, basis).reshape(n_o, -1, ny)
    dy = (np.einsum("okjn,jm->okmn", values, d_basis) / h[:, :, None, None]).reshape(n_o, -1, ny)
    states = full_states(model, s.ravel(), y.reshape(-1, ny))
    terms = _mapped(_balance_terms(model.functions, tau.size), n_o * k_n, states, np.repeat(ps, k_n, axis=0).T)
    terms = terms.reshape(n_o, s.shape[1], -1)
    n = model.cylinders
    n_drive = 1 if model.kind == "rigid" else n
    torques, resisting = terms[:, :, :n_drive], terms[:, :, n_drive]
    mass, force = np.split(terms[:, :, n_drive + 1:], 2, axis=2)
    omega_l = y[:, :, -1]
    c_d = ps[:, model.parameter_index("engine.cylinder_damping"), None]
    c_l = ps[:, model.parameter_index("load.damping"), None]
    if model.kind == "rigid":
        drive = torques[:, :, 0]
        loss = (c_l + n * c_d) * omega_l
        speeds, d_speeds = y, dy
    else:
        omega = y[:, :, n:2 * n]
        derived = [model.derived(p) for p in ps]
        c0 = np.array([d["output_damping"] for d in derived])[:, None]
        c1 = np.array([d["throw_damping"] for d in derived])[:, None]
        drive = np.sum(torques * omega, axis=2) / omega_l
        power = c_d * np.sum(omega**2, axis=2) + c_l * omega_l**2 + c0 * (omega[:, :, -1] - omega_l) ** 2
        if n > 1:
            power = power + c1 * np.sum(np.diff(omega, axis=2) ** 2, axis=2)
        loss = power / omega_l
        speeds, d_speeds = y[:, :, n:], dy[:, :, n:]
    defect_power = np.sum(speeds * (mass * d_speeds * omega_l[:, :, None] - force), axis=2)  # [W]
    indicated, load = np.sum(weights * drive, axis=1), np.sum(weights * resisting, axis=1)
    dissipated = np.sum(weights * loss, axis=1)
    defects = np.sum(weights * np.abs(defect_power) / omega_l, axis=1) / np.abs(indicated)
    kinetics = 0.5 * np.max(np.sum(mass * speeds**2, axis=2), axis=1) / np.abs(indicated)
    return [(CycleWork(indicated=float(i), load=float(l), dissipated=float(d)), float(e), float(k))
            for i, l, d, e, k in zip(indicated, load, dissipated, defects, kinetics)]
