"""The branch corrector's NumPy evaluation against the CasADi functions it replaces.

The Newton corrector of the continuation evaluates the collocation system with one buffered
call of the mapped interval function and solves with its condensed bordered Jacobian; the
Floquet multipliers and the period of a branch point come from that same evaluation. Here
both are checked against the CasADi ``jacobian`` function of the branch NLP (which IPOPT
uses) and against the steady solver's own ``blocks`` and ``period``.
"""

from __future__ import annotations

import dataclasses

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from enginedyn import build_model, load_config, steady_state
from enginedyn.solvers import branch_tracer, orbit, periodic

ROOT = Path(__file__).resolve().parents[2]
P_EFF = "operating_point.mean_effective_pressure"


@pytest.fixture(scope="module", params=["four_cylinder_rigid", "single_cylinder_soft_coupling"])
def tracer_and_point(request):
    model = build_model(load_config(ROOT / "configs" / f"{request.param}.yaml"))
    orbit = steady_state(model, parameters={P_EFF: 6e5})
    tracer = branch_tracer.Tracer(model, P_EFF, 5e5, 7e5)
    return model, tracer, tracer.point_from_orbit(orbit, 0.5)


def _perturbed(tracer, point, seed=0):
    """(z, q) of a branch system near the point, with a random arclength direction."""
    rng = np.random.default_rng(seed)
    t_w = rng.standard_normal(point.w.size)
    q = tracer.branch.layout.pack(tracer.p_base, tracer.e, tracer.scale, tracer.offset, point.mesh, point.w, point.u,
                                  t_w, 0.6)
    z = np.append(point.w + 1e-4 * rng.standard_normal(point.w.size), point.u + 1e-3)
    return z, q


def test_numpy_residual_and_condensed_step_equal_the_casadi_ones(tracer_and_point):
    _, tracer, point = tracer_and_point
    branch = tracer.branch
    z, q = _perturbed(tracer, point)
    g_ref, jac_ref = branch.jacobian(z, q)
    g, system = branch.evaluate(z, q)
    assert np.max(np.abs(g - np.asarray(g_ref).ravel())) <= 1e-14 * max(1.0, float(np.max(np.abs(g))))
    # the condensed Newton step solves the CasADi Jacobian's system
    part = branch.layout.unpack(q)
    step = branch.condensed(system, q).border(branch.arclength_row(part.t_w, float(part.t_u[0]))).solve(g)
    residual = np.asarray(ca.mtimes(jac_ref, ca.DM(step))).ravel() - g
    assert np.max(np.abs(residual)) <= 1e-9 * max(1.0, float(np.max(np.abs(g))))


def test_branch_point_multipliers_and_period_from_the_corrector(tracer_and_point):
    """A corrected point's orbit equals the post-processing that evaluates blocks and period itself."""
    model, tracer, point = tracer_and_point
    n_w = point.w.size
    result = tracer.correct(point.w, point.u, np.zeros(n_w), 1.0, point.mesh)  # the point itself
    assert result is not None
    sol, u = result
    assert sol.condensed is not None and sol.period is not None
    p = tracer.parameters(u)
    ours = periodic.periodic_orbit(model, tracer.steady, p, point.mesh, sol, 0, 0.0, outputs=False)
    plain = dataclasses.replace(sol, condensed=None, period=None)
    ref = periodic.periodic_orbit(model, tracer.steady, p, point.mesh, plain, 0, 0.0, outputs=False)
    assert ours.period == pytest.approx(ref.period, rel=1e-14)
    np.testing.assert_allclose(ours.floquet_multipliers, ref.floquet_multipliers, rtol=0, atol=1e-12)
    assert (ours.speed_min, ours.speed_max, ours.twist_max) == (ref.speed_min, ref.speed_max, ref.twist_max)


def test_batched_extremes_equal_extrema(tracer_and_point):
    _, tracer, point = tracer_and_point
    colloc = tracer.steady.colloc
    nodes = np.asarray(point.orbit.node_values)
    states = [nodes[:, :, i] for i in range(colloc.ny)]
    for state, (low, high) in zip(states, orbit.extremes(colloc.scheme, *states)):
        assert low == orbit.extrema(colloc.scheme, state, -1.0)[0][0]
        assert high == orbit.extrema(colloc.scheme, state, 1.0)[0][0]
