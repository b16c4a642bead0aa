"""The fold system of a flexible engine with the kinks of its mesh as unknowns.

On a flexible engine the mesh follows the solution: kink ``k`` of cylinder ``j`` is the mesh
boundary ``kappa_k`` where ``psi + z_j(psi)`` equals its nominal angle (:mod:`.mesh`). A steady
state of the discretization is then a solution of

- ``G(w, p, m(kappa)) = 0``: the steady collocation on the mesh ``m(kappa)`` (the regular
  points fixed, the kinks at ``kappa``);
- ``K(w, kappa) = kappa_k + z_j(kappa_k) - a_k = 0``: every kink on its boundary, with the twist
  ``z_j`` there the start node of the interval that the kink opens (linear in ``w``).

Its folds are where the Jacobian ``A = [G_w G_kappa; K_w I]`` of both in ``(w, kappa)`` is
singular, which is what a branch whose mesh follows the kinks turns at. They are not where
``G_w`` alone is singular: the two differ by ``psi^T G_kappa K_w v`` (the mesh's effect on the
fold direction), and where that is large, solving the fold system of ``G_w`` on a mesh and
moving the mesh onto the new kinks does not settle (the soft coupling's fold of the lower
strand in shaft stiffness at 700-1050 N m/rad: each move 0.95-1.9 times the one before).

Unknowns ``z = [w; kappa; u1; u2]``; equations ``[G; K; g; arclength]`` with ``g`` the last
component of ``[A b; c^T 0] [v; g] = [0; 1]`` (the borders as in :mod:`.fold_system`) and its
gradient ``g_z = -psi^T (A v)_z`` from one mapped AD call: the collocation residuals' second
derivatives in the interval unknowns, the interval's start ``s0`` and width ``h`` and the two
parameters, contracted with ``v`` (its ``kappa`` part moving ``s0`` and ``h``) and ``psi``.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .branch_system import tracked
from .collocation import BufferedCall, SystemEvaluation
from .fold_system import FoldEvaluation, Frame, chord_newton, sparse_solves
from .mesh import PlacedKinks
from .periodic import SteadySolver


@dataclass(frozen=True, eq=False)
class KinkLayout:
    """Where the kinks sit in the unknowns for one ordering of the mesh (``index``: the boundary
    of each kink), the CSparse solves on its patterns and the permutations to their nonzeros."""

    index: np.ndarray
    owners: np.ndarray
    shift: np.ndarray  # (K + 1, d): d mesh / d kappa
    bordered: ca.Function
    bordered_both: ca.Function
    newton: ca.Function
    m_perm: np.ndarray
    j_perm: np.ndarray
    kappa_rows: np.ndarray  # collocation rows of the G_kappa entries, kink by kink
    kappa_parts: list  # per kink: [(interval, s0 weight, h weight)]
    node_cols: np.ndarray  # the twist unknown of each kink's boundary node


@dataclass(frozen=True, eq=False)
class KinkFoldSystem:
    """The fold system of one flexible steady solver with its kinks as unknowns, in the
    parameters ``p[columns]`` (built once, kept on the solver)."""

    steady: SteadySolver
    columns: tuple[int, int]
    track: np.ndarray
    evaluation: ca.Function  # mapped: (blocks, s0, h, p, scale, offset) -> res, end, quad, J_res, J_end, J_p, J_s0, J_h
    gradient: ca.Function  # mapped: (.., v, ds0, dh, psi) -> H_yb, H_s0, H_h, H_p (summed)
    b_rows: np.ndarray
    c_cols: np.ndarray
    flip: bool = False
    layouts: dict = field(default_factory=dict)
    _local: threading.local = field(default_factory=threading.local)

    def _call(self, name, fn: ca.Function, *args) -> list[np.ndarray]:
        calls = self._local.__dict__.setdefault("calls", {})
        if name not in calls:
            calls[name] = BufferedCall(fn)
        return calls[name](*args)

    def layout(self, index: np.ndarray) -> KinkLayout:
        key = tuple(int(i) for i in index)
        if key not in self.layouts:
            self.layouts[key] = _layout(self, np.asarray(key, dtype=int))
        return self.layouts[key]

    def start(self, w: np.ndarray, u: np.ndarray, placed: PlacedKinks) -> np.ndarray:
        """The unknowns z from w and u on the mesh ``placed.mesh``."""
        return np.concatenate([w, placed.mesh[placed.index], u])

    def mesh(self, kappa: np.ndarray, placed: PlacedKinks) -> np.ndarray:
        """The mesh with the kinks at ``kappa`` (the regular points of ``placed.mesh``)."""
        return placed.mesh + self.layout(placed.index).shift @ (kappa - placed.mesh[placed.index])

    def evaluate(self, z: np.ndarray, frame: Frame, placed: PlacedKinks, with_jacobian: bool = True) -> FoldEvaluation:
        """The system at z, the kinks' template ``placed`` (its regular points, their order and
        the kinks' target angles); ``frame.mesh`` is not read."""
        colloc = self.steady.colloc
        n, ny, d = colloc.n_unknowns, colloc.ny, placed.index.size
        lay = self.layout(placed.index)
        w, kappa, u = z[:n], z[n:n + d], z[n + d:]
        mesh = self.mesh(kappa, placed)
        p = frame.parameters(u)
        nan = FoldEvaluation(np.full(n + d + 2, math.nan), None, np.full(n + d, math.nan), None)
        if not bool(np.all(np.diff(mesh) > 0)):
            return nan
        res, end, quad, j_res, j_end, j_p, j_s0, j_h = self._call("evaluation", self.evaluation, w, mesh[:-1],
                                                                  np.diff(mesh), p, frame.scale, frame.offset)
        n_res, k_n = ny * colloc.degree, colloc.intervals
        system = SystemEvaluation(g=np.concatenate([res, colloc.continuity(w, end)]), j_res=j_res.reshape(-1, n_res).T,
                                  j_end=j_end.reshape(-1, ny).T, quad=quad.reshape(1, k_n), j_p=j_p.reshape(-1, n_res).T)
        entries = system.jacobian_entries()
        j_s0, j_h = j_s0.reshape(k_n, n_res), j_h.reshape(k_n, n_res)
        g_kappa = np.concatenate([a * j_s0[i] + b * j_h[i] for parts in lay.kappa_parts for i, a, b in parts])
        scale_twist = frame.scale[lay.owners]
        kink_entries = np.concatenate([g_kappa, scale_twist, np.ones(d)])
        if not (np.all(np.isfinite(entries)) and np.all(np.isfinite(kink_entries))):
            return nan
        twist = frame.offset[lay.owners] + frame.scale[lay.owners] * w[lay.node_cols]
        kinks = kappa + twist - placed.targets
        m_nonzeros = np.concatenate([entries, kink_entries, frame.b, frame.c, [0.0]])[lay.m_perm]
        if with_jacobian:
            vg, psih = self._call(("both", lay.index.tobytes()), lay.bordered_both, m_nonzeros)
            psi = psih[:n + d]
        else:
            vg, psi = self._call(("one", lay.index.tobytes()), lay.bordered, m_nonzeros)[0], None
        v, g = vg[:n + d], float(vg[n + d])
        track = self.track
        weight = frame.state_weight / track.size
        arc = weight * float(frame.t_w[track] @ (w[track] - frame.w_pred[track])) + float(frame.t_u @ (u - frame.u_pred))
        evaluation = FoldEvaluation(np.concatenate([system.g, kinks, [g, arc]]), system, v, psi)
        if with_jacobian:
            lam = np.array([frame.e1[self.columns[0]], frame.e2[self.columns[1]]])
            dm = lay.shift @ v[n:]
            n_col = colloc.intervals * colloc.degree * ny
            h_yb, h_s0, h_h, h_p = self._call("gradient", self.gradient, w, mesh[:-1], np.diff(mesh), p, frame.scale,
                                              frame.offset, v[:n], dm[:-1], np.diff(dm), psi[:n_col])
            h_kappa = lay.shift[:-1].T @ (h_s0 - h_h) + lay.shift[1:].T @ h_h
            g_w, g_k, g_u = -h_yb, -h_kappa, -h_p * lam
            evaluation.g_z = np.concatenate([g_w, g_k, g_u])
            big_g_u1, big_g_u2 = (system.parameter_derivative(x) for x in (np.array([lam[0], 0.0]), np.array([0.0, lam[1]])))
            evaluation.jacobian = np.concatenate([
                entries, kink_entries, big_g_u1, [g_u[0], frame.t_u[0]], big_g_u2, [g_u[1], frame.t_u[1]], g_w, g_k,
                frame.t_w[track] * weight])[lay.j_perm]
            evaluation.quadratic = float(h_yb @ v[:n] + h_kappa @ v[n:]) / (float(np.linalg.norm(psi)) * float(v @ v))
        return evaluation

    def solve(self, placed: PlacedKinks, jacobian: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """The Newton step on the layout of ``placed``'s kinks."""
        lay = self.layout(placed.index)
        return self._call(("newton", lay.index.tobytes()), lay.newton, jacobian, rhs)[0]

    def correct(self, z: np.ndarray, frame: Frame, placed: PlacedKinks, floor: float):
        """Newton's method from z (:func:`.fold_system.chord_newton`; an iterate whose mesh is not
        increasing has a NaN residual, and the correction fails)."""
        return chord_newton(lambda x, full=True: self.evaluate(x, frame, placed, with_jacobian=full),
                            lambda jac, rhs: self.solve(placed, jac, rhs), z, floor)

    def tangent(self, z: np.ndarray, frame: Frame, placed: PlacedKinks) -> tuple[np.ndarray, np.ndarray]:
        """Unit tangent (w and u parts; arclength metric) at z, oriented along the hyperplane
        normal ``(frame.t_w, frame.t_u)``."""
        ev = self.evaluate(z, frame, placed)
        rhs = np.zeros(z.size)
        rhs[-1] = 1.0
        x = self.solve(placed, ev.jacobian, rhs)
        n, d, track = self.steady.colloc.n_unknowns, placed.index.size, self.track
        norm = math.sqrt(frame.state_weight * float(x[:n][track] @ x[:n][track]) / track.size
                         + float(x[n + d:] @ x[n + d:]))
        return x[:n] / norm, x[n + d:] / norm


def kink_fold_system(steady: SteadySolver, columns: tuple[int, int]) -> KinkFoldSystem:
    """The fold system with the kinks as unknowns of the flexible ``steady`` in ``p[columns]``
    (built once, kept on ``steady``)."""
    key = ("kink_fold", tuple(int(c) for c in columns))
    if key not in steady.cache:
        steady.cache[key] = _build(steady, key[1])
    return steady.cache[key]


def _build(steady: SteadySolver, columns: tuple[int, int]) -> KinkFoldSystem:
    colloc = steady.colloc
    (yb, s0, h, p, *_), res, end, quad = colloc.interval_expressions
    chosen = ca.vertcat(*(p[c] for c in columns))
    outputs = {"res": res, "end": end, "quad": quad, "J_res": ca.jacobian(res, yb), "J_end": ca.jacobian(end, yb),
               "J_p": ca.jacobian(res, chosen), "J_s0": ca.jacobian(res, s0), "J_h": ca.jacobian(res, h)}
    fn = colloc.interval_view("kink_interval_evaluation", {k: ca.densify(x) for k, x in outputs.items()})
    evaluation = fn.map("kink_interval_evaluations", "serial", colloc.intervals, [3, 4, 5], [])
    v, ds0, dh, psi = ca.SX.sym("v", yb.size1()), ca.SX.sym("ds0"), ca.SX.sym("dh"), ca.SX.sym("psi", res.size1())
    # psi^T (A v) of one interval: the end values are linear in yb and free of s0 and h
    hv = ca.dot(psi, ca.jtimes(res, yb, v) + ca.jacobian(res, s0) * ds0 + ca.jacobian(res, h) * dh)
    grads = {"H_yb": ca.gradient(hv, yb), "H_s0": ca.gradient(hv, s0), "H_h": ca.gradient(hv, h),
             "H_p": ca.jacobian(hv, chosen).T}
    gfn = colloc.interval_view("kink_interval_fold_gradient", {k: ca.densify(x) for k, x in grads.items()},
                               {"v": v, "ds0": ds0, "dh": dh, "psi": psi})
    gradient = gfn.map("kink_interval_fold_gradients", "serial", colloc.intervals, [3, 4, 5], [3])
    n = colloc.n_unknowns
    return KinkFoldSystem(steady=steady, columns=columns, track=tracked(colloc), evaluation=evaluation,
                          gradient=gradient, b_rows=n - colloc.ny + np.arange(colloc.ny), c_cols=np.arange(colloc.ny))


def _layout(system: KinkFoldSystem, index: np.ndarray) -> KinkLayout:
    steady = system.steady
    colloc = steady.colloc
    n, ny, k_n = colloc.n_unknowns, colloc.ny, colloc.intervals
    n_res, width, d = ny * colloc.degree, ny * (colloc.degree + 1), index.size
    owners = np.asarray(steady.kink_mesh.kink_owners, dtype=int)
    shift = np.zeros((k_n + 1, d))
    shift[index, np.arange(d)] = 1.0
    shift[k_n, index == 0] = 1.0  # the start kink closes the mesh too
    # G_kappa: interval i depends on its start (shift[i]) and width (shift[i + 1] - shift[i])
    parts, rows, cols = [], [], []
    for k in range(d):
        touched = sorted({int(i) % k_n for i in (index[k] - 1, index[k])})
        kp = [(i, shift[i, k], shift[i + 1, k] - shift[i, k]) for i in touched]
        kp = [(i, a, b) for i, a, b in kp if a != 0.0 or b != 0.0]
        parts.append(kp)
        for i, _, _ in kp:
            rows.append(i * n_res + np.arange(n_res))
            cols.append(np.full(n_res, n + k))
    kappa_rows = np.concatenate(rows)
    node_cols = index * width + owners
    kink_rows = n + np.arange(d)
    k_r = np.concatenate([kappa_rows, kink_rows, kink_rows])
    k_c = np.concatenate([np.concatenate(cols), node_cols, kink_rows])
    size = n + d
    b_rows, c_cols = system.b_rows, system.c_cols
    m_pattern, m_perm = colloc.extended_pattern(
        size + 1, np.concatenate([k_r, b_rows, np.full(c_cols.size + 1, size)]),
        np.concatenate([k_c, np.full(b_rows.size, size), c_cols, [size]]))
    collocation = np.arange(k_n * n_res)
    border = np.concatenate([collocation, [size, size + 1]])
    track = system.track
    j_pattern, j_perm = colloc.extended_pattern(
        size + 2, np.concatenate([k_r, border, border, np.full(size, size), np.full(track.size, size + 1)]),
        np.concatenate([k_c, np.full(border.size, size), np.full(border.size, size + 1), np.arange(size), track]))
    bordered, bordered_both, newton = sparse_solves("kink_fold", m_pattern, j_pattern, size)
    return KinkLayout(index=index, owners=owners, shift=shift, bordered=bordered, bordered_both=bordered_both,
                      newton=newton, m_perm=m_perm, j_perm=j_perm, kappa_rows=kappa_rows, kappa_parts=parts,
                      node_cols=node_cols)
