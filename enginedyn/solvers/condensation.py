"""Condensation of the periodic collocation Jacobian: the Newton systems of the corrector and
the Floquet multipliers from the same per-interval blocks.

The Jacobian of the collocation residual (:mod:`.collocation`) couples the unknowns of interval
``k``, its start ``x_k`` (ny) and its collocation values ``c_k`` (ny d), only through

    collocation rows   G0_k x_k + Gc_k c_k          (ny d rows)
    continuity rows    x_{k+1} - E0_k x_k - Ec_k c_k (ny rows, x_K = x_0)

with ``[G0_k, Gc_k]`` and ``[E0_k, Ec_k]`` the interval's ``J_res`` and ``J_end``. As AUTO-07p
does, the collocation values are eliminated per interval (``Gc_k`` is regular for intervals
shorter than the fastest time scale), which leaves the cyclic block system of the boundary
states ``x_{k+1} - Phi_k x_k = ...`` with the transfer matrices ``Phi_k = E0_k - Ec_k Gc_k^-1 G0_k``
(their product is the monodromy matrix). That system, with ``m`` bordering columns (the
derivatives along continuation parameters) and rows (arclength conditions), is solved by cyclic
reduction: at each of ``ceil(log2 K)`` levels every other boundary state is eliminated from the
pair of equations that share it by an orthogonal (QR) transformation of its two blocks (stable
whatever the growth of ``Phi_k``, on unstable orbits too), all pairs at once; the border rows are
reduced alongside. The last system, of ``ny + m`` unknowns, is dense. Back-substitution recovers
the eliminated boundary states level by level and then the collocation values.

Everything is batched over the intervals in NumPy (stacked small blocks, no loop per interval);
the factorization is split from the right-hand side, so chord steps and several borders reuse it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


def interval_blocks(j_res: np.ndarray, j_end: np.ndarray, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """The per-interval Jacobians side by side (``J_res`` (ny d, K w), ``J_end`` (ny, K w), with
    ``w = ny (d + 1)``) as stacks: ``(G (K, ny d, w), E (K, ny, w))``."""
    j_res, j_end = np.asarray(j_res, dtype=float), np.asarray(j_end, dtype=float)
    n_res, width = j_res.shape[0], ny + j_res.shape[0]
    k_n = j_res.shape[1] // width
    return (j_res.reshape(n_res, k_n, width).transpose(1, 0, 2),
            j_end.reshape(ny, k_n, width).transpose(1, 0, 2))


def monodromy(transfer: np.ndarray) -> np.ndarray:
    """``Phi_{K-1} ... Phi_1 Phi_0`` of the transfer matrices (K, ny, ny), by products of
    neighbouring pairs (ceil(log2 K) batched products); of each orbit of a stack (P, K, ny, ny)."""
    phis = transfer
    while phis.shape[-3] > 1:
        n = phis.shape[-3] // 2 * 2
        phis = np.concatenate([phis[..., 1:n:2, :, :] @ phis[..., 0:n:2, :, :], phis[..., n:, :, :]], axis=-3)
    return phis[..., 0, :, :]


def multipliers(transfer: np.ndarray) -> np.ndarray:
    """Floquet multipliers (eigenvalues of the monodromy matrix), largest modulus first; (P, ny)
    of each orbit of a stack of transfer matrices (P, K, ny, ny)."""
    mult = np.linalg.eigvals(monodromy(transfer))
    return np.take_along_axis(mult, np.argsort(-np.abs(mult), axis=-1), axis=-1)


def kinematic_states(pattern: np.ndarray) -> np.ndarray:
    """The states whose rates depend on none of them (``pattern[i, j]`` false for i, j among
    them, with ``pattern`` the structure (ny, ny) of the orbit ODE's Jacobian): the twists of
    the flexible orbit, whose rates are speed differences. Chosen greedily, the state with the
    most dependences among the candidates dropped first."""
    pattern = np.asarray(pattern, dtype=bool)
    chosen = np.flatnonzero(~np.diag(pattern))
    while chosen.size:
        links = pattern[np.ix_(chosen, chosen)].sum(axis=1) + pattern[np.ix_(chosen, chosen)].sum(axis=0)
        if not links.any():
            break
        chosen = np.delete(chosen, np.argmax(links))
    return chosen


def stage_inverses(gc: np.ndarray, ny: int, kinematic: np.ndarray | None = None) -> np.ndarray:
    """The inverses of the intervals' stage blocks ``G_c`` (K, ny d, ny d), stage by stage in the
    order of the states.

    ``kinematic``: states whose rates depend on none of them (:func:`kinematic_states`). Their
    rows and columns of ``G_c`` hold only the collocation derivative matrix, the same block in
    every interval (checked; else the plain batched inverse): the inverse is then formed from
    that block's inverse (once) and the inverses of the Schur complements of the other states
    (a smaller system per interval: 20 instead of 36 unknowns for the four-cylinder flexible
    engine)."""
    if kinematic is None or not len(kinematic):
        return np.linalg.inv(gc)
    n = gc.shape[1]
    stages = np.arange(n // ny)[:, None] * ny
    a = (stages + np.asarray(kinematic)[None, :]).ravel()
    b = (stages + np.setdiff1d(np.arange(ny), kinematic)[None, :]).ravel()
    g_aa = gc[:, a][:, :, a]
    if not np.all(g_aa == g_aa[0]):
        return np.linalg.inv(gc)
    n_a, a_inv = a.size, np.linalg.inv(g_aa[0])
    rows_b = gc[:, b]
    left = a_inv @ gc[:, a][:, :, b]  # (K, n_a, n_b)
    right = rows_b[:, :, a] @ a_inv  # (K, n_b, n_a)
    blocks = np.empty_like(gc)  # the inverse with the kinematic states first
    s_inv = blocks[:, n_a:, n_a:] = np.linalg.inv(rows_b[:, :, b] - rows_b[:, :, a] @ left)
    upper = blocks[:, :n_a, n_a:] = -left @ s_inv
    blocks[:, :n_a, :n_a] = a_inv - upper @ right
    blocks[:, n_a:, :n_a] = -s_inv @ right
    order = np.argsort(np.concatenate([a, b]))
    return blocks.reshape(gc.shape[0], -1)[:, (order[:, None] * n + order[None, :]).ravel()].reshape(gc.shape)


@dataclass(frozen=True, eq=False)
class Level:
    """One level of the reduction of ``n`` boundary equations ``x_{i+1} = T_i [x_i; u] + f_i``
    (i cyclic, ``T_i = [Phi_i, beta_i]``): the pair (2j, 2j + 1), j < n // 2, gives up
    ``x_{2j+1} = T_2j [x_2j; u] + f_2j`` and leaves ``x_{2j+2} = Phi_2j+1 (T_2j [x_2j; u] + f_2j)
    + beta_2j+1 u + f_2j+1``; with ``n`` odd the last equation is kept."""

    n: int
    given_up: np.ndarray  # (P, ny, ny + m): T_2j of the pairs
    carry: np.ndarray  # (P, ny, ny): Phi_2j+1, which takes f_2j into the new equation


def reduce_cycle(steps: np.ndarray, ny: int) -> tuple[list[Level], np.ndarray]:
    """The levels of the cyclic reduction of ``x_{i+1} = steps_i [x_i; u] + f_i`` (steps (n, ny,
    ny + m)) and the last equation's ``[M, B]``: ``x_0 = M x_0 + B u + F``."""
    levels = []
    while steps.shape[0] > 1:
        n, p = steps.shape[0], steps.shape[0] // 2
        given_up, carry = steps[0:2 * p:2], steps[1:2 * p:2, :, :ny]
        pair = carry @ given_up
        pair[:, :, ny:] += steps[1:2 * p:2, :, ny:]
        levels.append(Level(n=n, given_up=given_up, carry=carry))
        steps = np.concatenate([pair, steps[2 * p:]])
    return levels, steps[0]


def cyclic_solve(levels: list[Level], last: np.ndarray, f: np.ndarray) -> np.ndarray:
    """x (n, ny, r) of ``x_{i+1} = Phi_i x_i + f_i`` (cyclic; no border) from its reduction
    ``(levels, last)`` (:func:`reduce_cycle`), for r right-hand sides ``f`` (n, ny, r)."""
    given = []
    for level in levels:
        p = level.given_up.shape[0]
        given.append(f[0:2 * p:2])
        f = np.concatenate([level.carry @ given[-1] + f[1:2 * p:2], f[2 * p:]])
    x = np.linalg.solve(np.eye(last.shape[0]) - last, f[0])[None]
    for level, f_given in zip(reversed(levels), reversed(given)):
        full = np.empty((level.n, *x.shape[1:]))
        full[0::2] = x
        full[1::2] = level.given_up @ x[:level.given_up.shape[0]] + f_given
        x = full
    return x


class Condensation:
    """The collocation Jacobian in ``w`` of one evaluation, bordered by ``m`` columns, condensed.

    ``j_res``, ``j_end`` as in :class:`~.collocation.SystemEvaluation`; ``column`` (n_w, m) the
    bordering columns (e.g. dG/du along the continuation direction), none by default.
    ``transfer`` (K, ny, ny) holds the transfer matrices, ``reduction`` the levels of the cyclic
    reduction and the monodromy matrix (with the border columns' share), made on first use.
    ``kinematic``: states whose rates depend on none of them (:func:`stage_inverses`). The
    inverses of the stage blocks are formed only for solves (:meth:`border`,
    :meth:`solve_transposed`); the transfer matrices alone (the Floquet multipliers) take a
    batched LU solve with ny right-hand sides per interval instead.
    """

    def __init__(self, j_res: np.ndarray, j_end: np.ndarray, ny: int, column: np.ndarray | None = None,
                 kinematic: np.ndarray | None = None):
        g, e = interval_blocks(j_res, j_end, ny)
        self.ny, self.intervals, self.n_res = ny, g.shape[0], g.shape[1]
        self.width = ny + self.n_res
        column = np.zeros((self.intervals * self.width, 0)) if column is None else np.asarray(column, dtype=float)
        self.m = column.shape[1]
        col_res = column[:self.intervals * self.n_res].reshape(self.intervals, self.n_res, self.m)
        self._g, self._e, self._kinematic = g, e, kinematic
        self._columns = col_res, column[self.intervals * self.n_res:].reshape(self.intervals, ny, self.m)

    @cached_property
    def gc_inv(self) -> np.ndarray:
        """The inverses of the stage blocks G_c (K, ny d, ny d)."""
        return stage_inverses(self._g[:, :, self.ny:], self.ny, self._kinematic)

    @cached_property
    def s(self) -> np.ndarray:
        """``S_k = Gc^-1 [G0_k, column_k]`` (K, ny d, ny + m): ``c_k = Gc^-1 r_k - S_k [x_k; u]``
        (by the inverses once they are made, else by a batched LU solve)."""
        if "gc_inv" in self.__dict__:
            return self.gc_inv @ self._stage_rhs
        return np.linalg.solve(self._g[:, :, self.ny:], self._stage_rhs)

    @property
    def _stage_rhs(self) -> np.ndarray:
        """``[G0_k, column_k]`` (K, ny d, ny + m)."""
        return np.concatenate([self._g[:, :, :self.ny], self._columns[0]], axis=2)

    @cached_property
    def ec_gc_inv(self) -> np.ndarray:
        """``Ec_k Gc_k^-1`` (K, ny, ny d): the collocation rows' share of the continuity rows."""
        return self._e[:, :, self.ny:] @ self.gc_inv

    @cached_property
    def steps(self) -> np.ndarray:
        """``[Phi_k, beta_k]`` (K, ny, ny + m) of ``x_{k+1} = [Phi_k, beta_k] [x_k; u] + f_k``, with
        ``f_k`` = (continuity rhs) + Ec Gc^-1 (collocation rhs)."""
        return np.concatenate([self._e[:, :, :self.ny], -self._columns[1]], axis=2) - self._e[:, :, self.ny:] @ self.s

    @property
    def transfer(self) -> np.ndarray:
        """The transfer matrices ``Phi_k`` (K, ny, ny)."""
        return self.steps[:, :, :self.ny]

    @cached_property
    def reduction(self) -> tuple[list[Level], np.ndarray]:
        """The levels of the cyclic reduction and the last equation's ``[M, B]`` (ny, ny + m):
        ``x_0 = M x_0 + B u + F`` with M the monodromy matrix."""
        return reduce_cycle(self.steps, self.ny)

    @cached_property
    def transposed_reduction(self) -> tuple[list[Level], np.ndarray]:
        """The cyclic reduction of the transposed system (:meth:`solve_transposed`): transfer
        matrices ``Phi_{K-1-i}^T``."""
        return reduce_cycle(np.ascontiguousarray(self.transfer[::-1].transpose(0, 2, 1)), self.ny)

    def solve_transposed(self, rhs: np.ndarray) -> np.ndarray:
        """``J^T lam = rhs`` for the unbordered Jacobian (m = 0; an adjoint solve): ``rhs``
        (n_w,) or (n_w, r) in the order of the unknowns, ``lam`` in the order of the rows.

        With ``lam`` = (mu_k on the collocation rows, nu_k on the continuity rows), the columns
        of c_k give ``mu_k = Gc_k^-T (b^c_k + Ec_k^T nu_k)`` and those of x_k then
        ``nu_{k-1} = Phi_k^T nu_k + b^x_k - (Gc_k^-1 G0_k)^T b^c_k``: the cyclic system of the
        boundary states run backwards, solved by the same reduction.
        """
        if self.m:
            raise ValueError("solve_transposed: the bordered Jacobian has no transposed solve")
        k_n, ny = self.intervals, self.ny
        rhs = np.asarray(rhs, dtype=float)
        b = rhs.reshape(k_n, self.width, -1)
        b_x, b_c = b[:, :ny], b[:, ny:]
        f = b_x - np.einsum("kcn,kcr->knr", self.s[:, :, :ny], b_c)
        levels, last = self.transposed_reduction
        nu = cyclic_solve(levels, last, f[::-1])[::-1]
        mu = np.einsum("kji,kjr->kir", self.gc_inv, b_c) + np.einsum("kji,kjr->kir", self.ec_gc_inv, nu)
        return np.concatenate([mu.reshape(k_n * self.n_res, -1), nu.reshape(k_n * ny, -1)]).reshape(rhs.shape)

    def border(self, row: np.ndarray | None = None) -> "BorderedSolve":
        """The factorization of the Jacobian bordered by the columns and by the rows ``row``
        (m, n_w + m): the last m entries multiply the bordering unknowns ``u``."""
        k_n, ny, m = self.intervals, self.ny, self.m
        if "s" not in self.__dict__:  # the solves need the inverses: made first, S from them
            self.s = self.gc_inv @ self._stage_rhs
        levels, last = self.reduction
        if m == 0:  # no border: the last system is I - M
            return BorderedSolve(self, np.zeros((0, k_n, self.n_res)), [None] * len(levels), np.eye(ny) - last)
        row = np.asarray(row, dtype=float).reshape(m, -1)
        blocks = row[:, :k_n * self.width].reshape(m, k_n, self.width)
        a_c = blocks[:, :, ny:]  # (m, K, ny d): on the collocation values, eliminated through c_k
        h = np.einsum("rkn,kno->rko", a_c, self.gc_inv)  # the rows' share of Gc^-1 r_k
        # a x + corner u, with x (m, n, ny) the boundary states left at a level
        reduced = blocks[:, :, :ny] - np.einsum("rkn,kno->rko", a_c, self.s[:, :, :ny])
        corner = row[:, k_n * self.width:] - np.einsum("rkn,kno->ro", a_c, self.s[:, :, ny:])
        shares = []  # per level: the rows' coefficients (m, P, ny) of the given-up states, which take f_2j
        for level in levels:
            p = level.given_up.shape[0]
            odd = reduced[:, 1:2 * p:2]
            shares.append(odd)
            through = np.einsum("rpn,pno->rpo", odd, level.given_up)  # (m, P, ny + m)
            reduced = reduced[:, 0::2].copy()
            reduced[:, :p] += through[:, :, :ny]
            corner = corner + through[:, :, ny:].sum(axis=1)
        matrix = np.eye(ny + m)
        matrix[:ny] -= last  # [I - M, -B]
        matrix[ny:] = np.concatenate([reduced[:, 0], corner], axis=1)
        return BorderedSolve(self, h, shares, matrix)


@dataclass(frozen=True, eq=False)
class BorderedSolve:
    """``[[J, column], [row]]^-1 rhs`` from a :class:`Condensation` and its bordering rows."""

    condensation: Condensation
    h: np.ndarray  # (m, K, ny d): the rows' share of Gc^-1 r_k
    shares: list[np.ndarray | None]  # per level: the rows' coefficients of the given-up states (None: no border)
    matrix: np.ndarray  # (ny + m, ny + m): the last system, in x_0 and u

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """The solution (n_w + m,) for the right-hand side ``rhs`` = [collocation rows;
        continuity rows; border rows] (n_w + m,)."""
        cond = self.condensation
        k_n, ny, n_res, m = cond.intervals, cond.ny, cond.n_res, cond.m
        rhs = np.asarray(rhs, dtype=float)
        r_res = rhs[:k_n * n_res].reshape(k_n, n_res, 1)
        f = rhs[k_n * n_res:k_n * (n_res + ny)].reshape(k_n, ny, 1) + cond.ec_gc_inv @ r_res
        r_row = rhs[k_n * (n_res + ny):] - np.einsum("rkn,kn->r", self.h, r_res[:, :, 0]) if m else rhs[:0]
        levels, _ = cond.reduction
        given = []  # per level: f_2j of the given-up states
        for level, share in zip(levels, self.shares):
            p = level.given_up.shape[0]
            given.append(f[0:2 * p:2])
            if m:
                r_row = r_row - np.einsum("rpn,pn->r", share, given[-1][:, :, 0])
            f = np.concatenate([level.carry @ given[-1] + f[1:2 * p:2], f[2 * p:]])
        last = np.linalg.solve(self.matrix, np.concatenate([f[0, :, 0], r_row]))
        x, u = last[None, :ny, None], last[ny:, None]
        for level, f_given in zip(reversed(levels), reversed(given)):
            p = level.given_up.shape[0]
            full = np.empty((level.n, ny, 1))
            full[0::2] = x
            full[1::2] = level.given_up[:, :, :ny] @ x[:p] + f_given
            if m:
                full[1::2] += level.given_up[:, :, ny:] @ u
            x = full
        c = cond.gc_inv @ r_res - cond.s[:, :, :ny] @ x
        if m:
            c -= cond.s[:, :, ny:] @ u
        return np.concatenate([np.concatenate([x[:, :, 0], c[:, :, 0]], axis=1).ravel(), u[:, 0]])
