"""The condensed Newton steps of the steady solve against IPOPT and the sparse LU.

From one start on one mesh (the 6 bar state, warm from the 5.9 bar orbit: its polynomials on the
mesh through its kinks), :func:`~enginedyn.solvers.periodic.newton_on_mesh` and IPOPT alone
(:func:`~enginedyn.solvers.periodic.ipopt_on_mesh`) must reach the same collocation solution;
a chord step made in one scaling and used in another (:class:`~enginedyn.solvers.periodic.Chord`)
must equal the sparse LU solve of the Jacobian in the other scaling. Rigid (64 intervals) and
flexible (76 intervals, ny = 9) engines.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from enginedyn import build_model, load_config, steady_state
from enginedyn.solvers import periodic
from enginedyn.solvers.orbit import Profile

P_EFF = "operating_point.mean_effective_pressure"


@pytest.fixture(scope="module", params=["rigid", "flexible"])
def start(request):
    """(model, solver, p at 6 bar, w0, p_nlp, the 5.9 bar orbit) from that orbit on the mesh
    through its kinks (bundled config four_cylinder_<kind>)."""
    model = build_model(load_config(f"four_cylinder_{request.param}.yaml"))
    orbit = steady_state(model, parameters={P_EFF: 5.9e5})
    solver = periodic.steady_solver(model)
    profile = Profile.collocated(solver.colloc.scheme, np.asarray(orbit.node_values), np.asarray(orbit.mesh))
    p = model.parameters({P_EFF: 6e5})
    w0, p_nlp = periodic.start_on_mesh(solver, p, profile, solver.kink_mesh.mesh(profile.twists))
    return model, solver, p, w0, p_nlp, orbit


def test_newton_reaches_the_ipopt_solution(start):
    """Both to max |residual| <= 100 x the rounding floor (~1e-13), which leaves the weakly
    determined mean speed free by about 8e4 x the residual (docs/steady_state.md): the two agree
    to 1e-10 where each lies within that of the exact discrete solution."""
    solver, w0, p_nlp = start[1], start[3], start[4]
    newton, _, first = periodic.newton_on_mesh(solver, w0, p_nlp)
    ipopt = periodic.ipopt_on_mesh(solver, w0, p_nlp)
    assert newton.converged and ipopt.converged and newton.newton_steps >= 2 and first > 1e6 * newton.residual
    assert newton.residual <= 100 * solver.residual_floor
    assert np.max(np.abs(newton.w - ipopt.w)) <= 1e-10 * np.max(np.abs(ipopt.w))
    # the period of the last evaluation, when Newton ended on a fresh Jacobian, or else evaluated anew
    period = newton.period if newton.period is not None else periodic.evaluate_system(solver, newton.w, p_nlp).period
    assert period == pytest.approx(float(solver.period(ipopt.w, p_nlp)), rel=1e-12)


def test_chord_in_another_scaling_equals_the_sparse_lu(start):
    """The Jacobian made in the scaling of the start, used for the residual of the same node
    values in another scaling (twists and speed scales changed), gives the Newton step of that
    scaling: the sparse LU of the Jacobian assembled there."""
    _, solver, p, w0, p_nlp, _ = start
    colloc, nlp = solver.colloc, solver.layout.unpack(p_nlp)
    chord = periodic.Chord.of(periodic.evaluate_system(solver, w0, p_nlp), colloc.ny, nlp.scale)
    y = solver.node_values(w0, p_nlp)
    scale = nlp.scale * np.linspace(0.5, 3.0, colloc.ny)
    w1, p1 = solver.scaled(y, p, nlp.mesh, scale, nlp.offset + 0.1 * nlp.scale)
    system = periodic.evaluate_system(solver, w1, p1)
    pattern, perm = colloc.extended_pattern(colloc.n_unknowns, np.zeros(0, int), np.zeros(0, int))
    jac = sp.csc_matrix((system.jacobian_entries()[perm], pattern.row(), pattern.colind()), shape=pattern.shape)
    ref = spla.spsolve(jac, system.g)
    step = chord.step(system.g, scale)
    assert np.max(np.abs(step - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_steady_state_reports_its_newton_steps_and_ipopt_share(start):
    """A warm steady solve at 6 bar (the flexible mesh moved onto the kinks, each pass warm):
    Newton alone (IPOPT not called), the counts in the JSON summary; its mean speed and Floquet
    multipliers (from Newton's condensed Jacobian) equal IPOPT's solution on its final mesh."""
    model, solver, p, _, _, guess = start
    orbit = steady_state(model, parameters={P_EFF: 6e5}, guess=guess)
    summary = orbit.summary()
    assert summary["newton_steps"] == orbit.iterations >= 2 and summary["ipopt_iterations"] == 0
    assert summary["ipopt_time_s"] == 0.0 and orbit.self_check["passed"]
    profile = Profile.collocated(solver.colloc.scheme, np.asarray(guess.node_values), np.asarray(guess.mesh))
    w0, p_nlp = periodic.start_on_mesh(solver, p, profile, np.asarray(orbit.mesh))
    ipopt = periodic.ipopt_on_mesh(solver, w0, p_nlp)
    assert ipopt.converged and ipopt.iterations >= 2
    assert orbit.mean_speed == pytest.approx(4 * np.pi / float(solver.period(ipopt.w, p_nlp)), rel=1e-10)
    np.testing.assert_allclose(orbit.floquet_multipliers, periodic.floquet_multipliers(solver, ipopt.w, p_nlp),
                               rtol=0, atol=1e-9)


def test_cold_start_follows_the_kinks_within_its_newton_steps(start):
    """From the energy-balance guess (mesh through the static twist's kinks), Newton alone moves
    the mesh onto the kinks of its iterates at each fresh Jacobian: the orbit's kinks lie within
    the mesh tolerance of its boundaries, and IPOPT from the orbit's polynomials on its mesh
    reaches the same solution (mean speed, period and the Floquet multipliers, which come from
    Newton's last Jacobian)."""
    model, solver = start[0], start[1]
    orbit = steady_state(model)  # the config's 8 bar (at 6 bar this cold start needs IPOPT)
    assert orbit.ipopt_iterations == 0 and orbit.self_check["passed"]
    mesh = np.asarray(orbit.mesh)
    assert solver.moved_mesh(np.asarray(orbit.node_values).ravel(), mesh) is None
    p = model.parameters()
    w0, p_nlp = solver.scaled(np.asarray(orbit.node_values), p, mesh)
    ipopt = periodic.ipopt_on_mesh(solver, w0, p_nlp)
    assert ipopt.converged
    period = float(solver.period(ipopt.w, p_nlp))
    assert orbit.period == pytest.approx(period, rel=1e-10)
    np.testing.assert_allclose(orbit.floquet_multipliers, periodic.floquet_multipliers(solver, ipopt.w, p_nlp),
                               rtol=0, atol=1e-9)
