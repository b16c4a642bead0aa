"""Collocation meshes over one engine cycle with a boundary on every kink of the gas torque.

Cylinder ``j`` has its kinks (TDC and BDC) where its throw angle ``theta_j = phi_j + k pi``.
With the load angle ``psi`` as independent variable, they lie at ``psi = phi_j + k pi - z_j``
with the twist ``z_j = theta_j - psi`` there: for the rigid model exactly on the nominal angles,
for the flexible model shifted by the twist, so the mesh follows the solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

CYCLE = 4 * math.pi
MIN_WIDTH = 1e-10  # [rad] narrowest interval, where two kinks (nearly) coincide


def segment_counts(lengths: np.ndarray, intervals: int) -> np.ndarray:
    """Intervals per segment, in proportion to length, at least one each, ``intervals`` in all."""
    if intervals < lengths.size:
        raise ValueError(f"{intervals} intervals cannot resolve {lengths.size} kink-to-kink segments")
    share = lengths / lengths.sum() * intervals
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < intervals:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > intervals:
        candidates = np.where(counts > 1)[0]
        counts[candidates[np.argmin((share - counts)[candidates])]] -= 1
    return counts


def _kink_positions(twists: Callable[[np.ndarray, np.ndarray], np.ndarray], angles: np.ndarray,
                    owners: np.ndarray) -> np.ndarray:
    """The load angles psi at which psi + z_j(psi) = angle for every kink (cylinder j = its owner),
    by the secant method from psi = angle - z_j(angle), all kinks in one call of ``twists`` per
    iteration; each kink stops on its own test."""
    def residual(x: np.ndarray, active: np.ndarray) -> np.ndarray:
        return x + twists(owners[active], x) - angles[active]

    x0 = angles.astype(float).copy()
    x1 = x0 - twists(owners, x0)
    every = np.ones(angles.size, dtype=bool)
    f0, f1 = residual(x0, every), residual(x1, every)
    active = every.copy()
    for _ in range(30):
        active &= (f1 != f0) & (np.abs(f1) >= 1e-13)
        if not active.any():
            break
        x_new = x1[active] - f1[active] * (x1[active] - x0[active]) / (f1[active] - f0[active])
        x0[active], f0[active] = x1[active], f1[active]
        x1[active] = x_new
        f1[active] = residual(x_new, active)
    return x1


@dataclass(frozen=True)
class KinkMesh:
    """Mesh of ``cycles`` engine cycles ``[0, 4 pi cycles]`` for firing angles ``phi`` [rad].

    ``intervals`` per cycle is the number spread over the nominal kink-to-kink segments; a
    flexible engine adds one short interval for each kink that a twist moves off a shared
    nominal angle (``total`` intervals in all, a fixed number, so the NLP keeps its structure).
    Over several cycles (a period-2 orbit) the regular mesh is that of one cycle repeated, and
    each cycle's kinks follow that cycle's twist.
    """

    firing_angles: tuple[float, ...]
    intervals: int
    flexible: bool
    cycles: int = 1

    @property
    def length(self) -> float:
        """The span of the mesh [rad]."""
        return CYCLE * self.cycles

    @cached_property
    def _kinks(self) -> tuple[np.ndarray, np.ndarray]:
        """(nominal angle, cylinder index) of every kink in the span."""
        phi = np.asarray(self.firing_angles)
        angles = np.mod(np.add.outer(phi, np.arange(4 * self.cycles) * math.pi), self.length).ravel()
        angles[angles > self.length - 1e-9] = 0.0
        owners = np.repeat(np.arange(phi.size), 4 * self.cycles)
        # angles that agree to 1e-9 rad are one nominal kink: use one representative value
        order = np.argsort(angles)
        for a, b in zip(order[:-1], order[1:]):
            if angles[b] - angles[a] < 1e-9:
                angles[b] = angles[a]
        return angles, owners

    @cached_property
    def nominal(self) -> np.ndarray:
        """Distinct nominal kink angles in [0, 4 pi cycles), sorted."""
        return np.unique(self._kinks[0])

    @cached_property
    def _counts(self) -> np.ndarray:
        cuts = np.unique(np.concatenate([[0.0], self.nominal[self.nominal < CYCLE], [CYCLE]]))
        return segment_counts(np.diff(cuts), self.intervals)

    @cached_property
    def _base(self) -> np.ndarray:
        """The regular mesh from 0: each nominal kink-to-kink segment of the first cycle in equal
        intervals, repeated in every cycle."""
        cuts = np.unique(np.concatenate([[0.0], self.nominal[self.nominal < CYCLE], [CYCLE]]))
        one = np.concatenate([a + (b - a) * np.arange(n) / n for a, b, n in zip(cuts[:-1], cuts[1:], self._counts)])
        return np.concatenate([one + CYCLE * k for k in range(self.cycles)])

    @cached_property
    def _regular(self) -> np.ndarray:
        """The points of the regular mesh after 0 that are not nominal kinks."""
        inner = self._base[1:]
        return inner[~np.any(np.abs(inner[:, None] - self.nominal[None, :]) <= 1e-12, axis=1)]

    @cached_property
    def total(self) -> int:
        """Number of mesh intervals."""
        return self.mesh().size - 1

    def mesh(self, twists: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """Mesh boundaries (``total + 1``) over the span, from 0 (rigid) or from the first kink
        of the cylinders at 0 (flexible, a few mrad off 0) to ``length`` beyond.

        ``twists(j, psi)`` gives ``theta_j - psi`` for arrays of cylinders ``j`` and angles
        ``psi`` (flexible only); each kink is placed where ``psi + z_j(psi)`` equals its nominal
        angle (secant iteration).
        """
        if not self.flexible:
            return np.append(self._base, self.length)
        return self.placed(self.kink_positions(twists)).mesh

    def kink_positions(self, twists: Callable[[np.ndarray, np.ndarray], np.ndarray] | None) -> np.ndarray:
        """[rad] The load angle of every kink (order of :attr:`kink_owners`) where
        ``psi + z_j(psi)`` equals its nominal angle; the nominal angles for ``twists`` None."""
        angles, owners = self._kinks
        return angles.astype(float) if twists is None else _kink_positions(twists, angles, owners)

    @property
    def kink_owners(self) -> np.ndarray:
        """The cylinder (orbit state: its twist) of every kink, in the order of :meth:`placed`."""
        return self._kinks[1]

    def placed(self, moved: np.ndarray) -> "PlacedKinks":
        """The flexible mesh through the kinks at the load angles ``moved`` [rad] (one per kink,
        in the order of :attr:`kink_owners`): the regular points stay, and the mesh starts at the
        first kink of the cluster at 0 (not at 0), so that no kink ever wraps around from one
        end of the mesh to the other when the twist changes sign."""
        angles, owners = self._kinks
        moved = np.asarray(moved, dtype=float)
        regular = self._regular
        n_reg = regular.size
        if self.nominal[0] == 0.0:
            first = int(np.argmin(np.where(angles == 0.0, moved, np.inf)))
            start = float(moved[first])
            others = np.concatenate([regular, np.delete(moved, first)])
            shifted = start + np.mod(others - start, self.length)  # every point inside [start, start + length)
            wrap = np.insert(shifted[n_reg:] - others[n_reg:], first, 0.0)
            labels = np.concatenate([[n_reg + first], np.arange(n_reg), n_reg + np.delete(np.arange(moved.size), first)])
            points = np.concatenate([[start], shifted])
        else:
            start, wrap = 0.0, np.zeros(moved.size)
            labels = np.concatenate([[-1], np.arange(n_reg + moved.size)])
            points = np.concatenate([[0.0], regular, moved])
        order = np.argsort(points, kind="stable")
        mesh = np.append(points[order], start + self.length)
        if not np.all(np.diff(mesh) > 2 * MIN_WIDTH):  # keep the intervals ordered and open
            for k in range(1, mesh.size):
                mesh[k] = max(mesh[k], mesh[k - 1] + MIN_WIDTH)
        if mesh[-1] > start + self.length:  # a kink right before the end: squeeze the tail back
            mesh[-1] = start + self.length
            for k in range(mesh.size - 2, 0, -1):
                mesh[k] = min(mesh[k], mesh[k + 1] - MIN_WIDTH)
        index = np.empty(moved.size, dtype=int)
        sorted_labels = labels[order]
        is_kink = sorted_labels >= n_reg
        index[sorted_labels[is_kink] - n_reg] = np.nonzero(is_kink)[0]
        return PlacedKinks(mesh=mesh, index=index, targets=angles + wrap)


@dataclass(frozen=True)
class PlacedKinks:
    """A flexible mesh and where its kinks are: kink ``k`` (order of :attr:`KinkMesh.kink_owners`)
    is the boundary ``mesh[index[k]]`` (the start kink also closes the mesh at ``mesh[-1]``), and
    lies where ``psi + z_j(psi)`` equals ``targets[k]`` [rad] (its nominal angle, shifted by the
    span where the mesh's start wraps it)."""

    mesh: np.ndarray
    index: np.ndarray
    targets: np.ndarray
