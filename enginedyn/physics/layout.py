"""Multi-cylinder layout: firing order -> firing angles and crank positions (docs/model.md section 3)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def firing_angles(firing_order: Sequence[int] | None = None, firing_angles_deg: Sequence[float] | None = None) -> np.ndarray:
    """Firing angle phi_j [rad] of cylinders 1..N, from an even firing order or explicit angles.

    Cylinder ``c_k`` (the k-th entry of the firing order) fires at ``(k - 1) 4 pi / N``.
    """
    if (firing_order is None) == (firing_angles_deg is None):
        raise ValueError("give exactly one of firing_order or firing_angles_deg")
    if firing_angles_deg is not None:
        return np.radians(np.asarray(firing_angles_deg, dtype=float))
    n = len(firing_order)
    phi = np.empty(n)
    for k, cylinder in enumerate(firing_order):
        phi[cylinder - 1] = k * 4 * math.pi / n
    return phi


def crank_positions(phi: np.ndarray) -> np.ndarray:
    """psi_j = phi_j mod 2 pi [rad]: crank offset of each throw from throw 1."""
    return np.mod(np.asarray(phi, dtype=float), 2 * math.pi)
