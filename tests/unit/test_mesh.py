"""The collocation mesh: kinks on boundaries, one 4 pi window whatever the twist."""

import math

import numpy as np
import pytest

from enginedyn.physics.layout import firing_angles
from enginedyn.solvers.mesh import KinkMesh


@pytest.mark.parametrize("order", [[1, 3, 4, 2], [1, 5, 3, 6, 2, 4], [1]])
@pytest.mark.parametrize("amplitude", [0.0, 1e-3, 0.3])
def test_flexible_mesh_spans_one_cycle_with_every_kink_on_a_boundary(order, amplitude):
    phi = firing_angles(order)
    mesh_maker = KinkMesh(tuple(phi), 64, True)

    def twist(j, psi):  # a large, oscillating twist, different per throw (|dz/dpsi| < 1)
        return amplitude * (0.5 + 0.5 * np.sin(2 * psi + j)) * np.where(np.asarray(j) % 2, 1, -1)

    mesh = mesh_maker.mesh(twist)
    assert mesh.size == mesh_maker.total + 1  # the structure never changes
    assert mesh[-1] - mesh[0] == pytest.approx(4 * math.pi, abs=1e-12)
    assert np.all(np.diff(mesh) > 0)
    for j, f in enumerate(phi):
        for k in range(4):
            kink = f + k * math.pi  # theta_j = psi + z_j(psi) is at a dead centre on a boundary
            theta = mesh + np.array([twist(j, s) for s in mesh])
            distance = np.min(np.abs(np.mod(theta - kink + 2 * math.pi, 4 * math.pi) - 2 * math.pi))
            assert distance < 1e-9


def test_rigid_mesh_has_the_dead_centres_and_the_requested_intervals():
    mesh = KinkMesh(tuple(firing_angles([1, 3, 4, 2])), 64, False).mesh()
    assert mesh.size == 65 and mesh[0] == 0.0 and mesh[-1] == pytest.approx(4 * math.pi)
    for k in range(4):
        assert np.min(np.abs(mesh - k * math.pi)) < 1e-12
