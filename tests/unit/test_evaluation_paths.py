"""The fast evaluation paths of the steady solve against their plain references: the model
outputs of many states (common subexpressions merged, on buffers) against the outputs function
as built, and the collocation basis by Horner's rule against the Lagrange polynomials written
out (and its derivative against the complex-step derivative of those)."""

from __future__ import annotations

import numpy as np
import pytest

from enginedyn import build_model, load_config
from enginedyn.solvers.collocation import GaussLegendre, interpolate_nodes


@pytest.mark.parametrize("name", ["four_cylinder_rigid", "four_cylinder_flexible"])
def test_merged_outputs_equal_the_outputs_function(name):
    """One parameter vector for all states, or a column per state (a simulation's schedule)."""
    model = build_model(load_config(f"{name}.yaml"))
    rng = np.random.default_rng(7)
    speeds = np.concatenate([np.ones(model.nq), np.full(model.nx - model.nq, 300.0)])  # angles [rad], speeds [rad/s]
    x = rng.uniform(0.5, 2.0, (model.nx, 5)) * speeds[:, None]
    ps = np.repeat(model.p0[:, None], 5, axis=1) * rng.uniform(0.9, 1.1, (model.p0.size, 5))
    for p, columns in ((model.p0, np.repeat(model.p0[:, None], 5, axis=1)), (ps, ps)):
        ours = model.evaluate_outputs(x, p)
        for i in range(5):
            ref = model.outputs(x=x[:, i], p=columns[:, i])
            for key, value in ref.items():
                assert ours[key][i] == pytest.approx(float(value), rel=1e-14, abs=1e-300)


@pytest.mark.parametrize("degree", [3, 4, 6])
def test_horner_basis_equals_the_lagrange_polynomials(degree):
    scheme = GaussLegendre(degree)
    nodes = np.concatenate([[0.0], scheme.points])
    tau = np.linspace(-0.1, 1.1, 41)

    def lagrange(t):
        return np.array([np.prod([(t - nodes[r]) / (nodes[j] - nodes[r]) for r in range(degree + 1) if r != j], axis=0)
                         for j in range(degree + 1)])

    np.testing.assert_allclose(scheme.interpolation(tau), lagrange(tau), rtol=0, atol=1e-12)
    slope = lagrange(tau + 1e-30j).imag / 1e-30  # complex step: exact to rounding
    np.testing.assert_allclose(scheme.interpolation(tau, derivative=1), slope, rtol=0, atol=1e-11)
    assert scheme.interpolation(0.25).shape == (degree + 1,)


def test_one_state_per_angle_equals_the_full_interpolation():
    """The mesh placement reads one state per angle (a kink's twist): the same numbers as
    interpolating every state and picking."""
    scheme = GaussLegendre(4)
    rng = np.random.default_rng(2)
    mesh = np.sort(np.concatenate([[0.0, 4 * np.pi], rng.uniform(0, 4 * np.pi, 9)]))
    values = rng.standard_normal((mesh.size - 1, 5, 3))
    s = rng.uniform(-1.0, 14.0, 30)
    states = rng.integers(0, 3, 30)
    full = interpolate_nodes(scheme, values, mesh, s)
    np.testing.assert_allclose(interpolate_nodes(scheme, values, mesh, s, states=states),
                               full[np.arange(30), states], rtol=1e-14, atol=1e-15)
