"""The mesh extrapolation of the fold curves' passes (docs/continuation.md, "Fold curves")."""

from __future__ import annotations

import numpy as np
import pytest

from enginedyn.solvers.fold_curve import settled_mesh


def test_geometric_passes_extrapolate_to_their_limit():
    """Kinks that move by r times their last move at every pass settle on the sum of the series:
    from the passes m0, m1, m2 the limit m2 + (m2 - m1) r / (1 - r)."""
    limit = np.linspace(0.0, 4 * np.pi, 9)
    limit[3] += 0.01  # a kink boundary
    direction = np.zeros(9)
    direction[3], direction[6] = 1.0, -0.5
    r = 0.57
    m0, m1, m2 = (limit + 2e-3 * r ** k * direction for k in range(3))
    assert np.allclose(settled_mesh(m2, m2 - m1, m1 - m0), limit, rtol=0, atol=1e-13)


@pytest.mark.parametrize("r", [-0.65, -1.0, -1.4])
def test_swinging_passes_extrapolate_to_the_point_they_swing_about(r):
    """Kinks that swing back and forth about their limit, each move r < 0 times the one before
    (growing swings for r < -1), extrapolate to that limit from three passes."""
    limit = np.linspace(0.0, 4 * np.pi, 9)
    direction = np.zeros(9)
    direction[2], direction[5] = 1.0, 0.3
    m0, m1, m2 = (limit + 1e-3 * r ** k * direction for k in range(3))
    assert np.allclose(settled_mesh(m2, m2 - m1, m1 - m0), limit, rtol=0, atol=1e-13)


def test_no_extrapolation_without_a_settling_ratio():
    mesh = np.linspace(0.0, 1.0, 5)
    move = np.array([0.0, 1e-3, 0.0, 0.0, 0.0])
    assert settled_mesh(mesh, move, None) is mesh  # one move only
    assert settled_mesh(mesh, move, -0.2 * move) is mesh  # swings growing fivefold: r = -5
    assert settled_mesh(mesh, move, 1.1 * move) is mesh  # r = 0.91 > 0.8: too slow to trust
    assert settled_mesh(mesh, 0.2 * np.array([0, 1, 0, 0, 0.0]), 0.25 * np.array([0, 1, 0, 0, 0.0])) is mesh  # not increasing
