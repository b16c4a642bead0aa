"""The condensed collocation solve against the sparse LU of the whole system it replaces.

The Newton step of the bordered branch system (collocation Jacobian, the derivative along the
continuation parameter, the arclength row) and the plain collocation solve, by per-interval
elimination and cyclic reduction (:mod:`enginedyn.solvers.condensation`), are compared with
SuperLU on the assembled sparse Jacobian of CasADi's ``jacobian`` function; the monodromy matrix
of the transfer matrices with the one the sparse LU gives for the collocation system opened at
the end of the cycle. Rigid engine: 64 intervals (even at every level of the reduction);
flexible: 76 (odd counts at three levels).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from enginedyn import build_model, load_config, steady_state
from enginedyn.solvers import branch_tracer
from enginedyn.solvers.condensation import (
    Condensation,
    interval_blocks,
    kinematic_states,
    monodromy,
    multipliers,
    stage_inverses,
)

ROOT = Path(__file__).resolve().parents[2]
P_EFF = "operating_point.mean_effective_pressure"


@pytest.fixture(scope="module", params=["four_cylinder_rigid", "four_cylinder_flexible"])
def branch_system(request):
    """(tracer, z, q, residual, system, sparse Jacobian) near the steady state at 6 bar, with a
    random arclength direction."""
    model = build_model(load_config(ROOT / "configs" / f"{request.param}.yaml"))
    tracer = branch_tracer.Tracer(model, P_EFF, 5e5, 7e5)
    point = tracer.point_from_orbit(steady_state(model, parameters={P_EFF: 6e5}), 0.5)
    rng = np.random.default_rng(3)
    q = tracer.branch.layout.pack(tracer.p_base, tracer.e, tracer.scale, tracer.offset, point.mesh, point.w, point.u,
                                  rng.standard_normal(point.w.size), 0.6)
    z = np.append(point.w + 1e-4 * rng.standard_normal(point.w.size), point.u + 1e-3)
    g, system = tracer.branch.evaluate(z, q)
    jac = tracer.branch.jacobian(z, q)[1].tocsc()
    return tracer, q, g, system, sp.csc_matrix(jac)


def test_bordered_newton_step_equals_the_sparse_lu(branch_system):
    tracer, q, g, system, jac = branch_system
    branch = tracer.branch
    part = branch.layout.unpack(q)
    step = branch.condensed(system, q).border(branch.arclength_row(part.t_w, float(part.t_u[0]))).solve(g)
    ref = spla.spsolve(jac, g)
    scale = float(np.max(np.abs(ref)))
    assert np.max(np.abs(step - ref)) <= 1e-10 * scale
    assert np.max(np.abs(jac @ step - g)) <= 1e-13 * float(np.max(np.abs(g)))  # backward error: rounding


def test_plain_collocation_solve_equals_the_sparse_lu(branch_system):
    """No border (m = 0): the collocation Jacobian in w alone."""
    tracer, _, g, system, jac = branch_system
    n = g.size - 1
    x = Condensation(system.j_res, system.j_end, tracer.steady.colloc.ny).border().solve(g[:n])
    ref = spla.spsolve(jac[:n, :n], g[:n])
    assert np.max(np.abs(x - ref)) <= 1e-10 * float(np.max(np.abs(ref)))


def test_monodromy_equals_the_open_system_solved_by_sparse_lu(branch_system):
    """The last continuity condition Y_K0 = Y_00 cut open: with Y_00 = v given and Y_K0 a new
    unknown, the sparse solve gives Y_K0 = M v."""
    tracer, _, _, system, jac = branch_system
    colloc = tracer.steady.colloc
    ny, n = colloc.ny, colloc.n_unknowns
    g_w = jac[:n, :n].tolil()
    wrap_rows = n - ny + np.arange(ny)  # the last continuity rows hold +1 at the columns of Y_00
    g_w[wrap_rows, np.arange(ny)] = 0.0
    g_w = g_w.tocsc()
    opened = sp.hstack([g_w[:, ny:], sp.csc_matrix((np.ones(ny), (wrap_rows, np.arange(ny))), shape=(n, ny))]).tocsc()
    ref = spla.splu(opened).solve(-g_w[:, :ny].toarray())[-ny:]
    transfer = Condensation(system.j_res, system.j_end, ny).transfer
    m = monodromy(transfer)
    assert np.max(np.abs(m - ref)) <= 1e-10 * max(1.0, float(np.max(np.abs(ref))))
    np.testing.assert_allclose(np.sort_complex(multipliers(transfer)), np.sort_complex(np.linalg.eigvals(ref)),
                               rtol=0, atol=1e-9)


def test_transposed_solve_equals_the_sparse_lu(branch_system):
    """The adjoint solve G_w^T lam = b (two right-hand sides at once) by the reduction of the
    backward cyclic system, against SuperLU on the transposed sparse Jacobian."""
    tracer, _, g, system, jac = branch_system
    n = g.size - 1
    rhs = np.column_stack([g[:n], np.random.default_rng(5).standard_normal(n)])
    lam = Condensation(system.j_res, system.j_end, tracer.steady.colloc.ny).solve_transposed(rhs)
    ref = spla.splu(sp.csc_matrix(jac[:n, :n].T)).solve(rhs)
    assert np.max(np.abs(lam - ref)) <= 1e-10 * float(np.max(np.abs(ref)))
def test_buffered_sparse_lu_of_the_collocation_jacobian_equals_superlu(branch_system):
    """The map's Newton step (CSparse on the Jacobian's entries, on NumPy buffers) against SuperLU
    on CasADi's assembled Jacobian."""
    tracer, _, g, system, jac = branch_system
    n = g.size - 1
    x = tracer.steady.colloc.solve_jacobian(system, g[:n])
    ref = spla.spsolve(jac[:n, :n], g[:n])
    assert np.max(np.abs(x - ref)) <= 1e-10 * float(np.max(np.abs(ref)))


def test_stage_inverses_through_the_kinematic_states_equal_the_batched_inverse(branch_system):
    """The inverses of the stage blocks G_c formed from the twists' block (the collocation
    derivative matrix alone, inverted once) and the Schur complements of the speeds equal
    LAPACK's inverses; a block that differs between intervals falls back to those; the transfer
    matrices by the batched LU solve (no factorization for solves) equal those by the inverses."""
    tracer, _, _, system, _ = branch_system
    colloc = tracer.steady.colloc
    ny = colloc.ny
    kinematic = colloc.kinematic_states
    assert kinematic.tolist() == ([] if ny == 1 else list(range(tracer.model.cylinders)))  # the twists
    g, _ = interval_blocks(system.j_res, system.j_end, ny)
    gc = g[:, :, ny:]
    ref = np.linalg.inv(gc)
    assert np.max(np.abs(stage_inverses(gc, ny, kinematic) - ref)) <= 1e-12 * float(np.max(np.abs(ref)))
    if kinematic.size:
        moved = gc.copy()
        moved[3, kinematic[0], kinematic[0]] *= 1.5  # a twist rate depending on its twist in one interval
        np.testing.assert_allclose(stage_inverses(moved, ny, kinematic), np.linalg.inv(moved), rtol=0, atol=0)
    lazy = Condensation(system.j_res, system.j_end, ny, kinematic=kinematic)
    solving = Condensation(system.j_res, system.j_end, ny, kinematic=kinematic)
    solving.border()
    assert "gc_inv" not in lazy.__dict__ and "gc_inv" in solving.__dict__
    assert np.max(np.abs(lazy.transfer - solving.transfer)) <= 1e-11 * float(np.max(np.abs(solving.transfer)))
    assert "gc_inv" not in lazy.__dict__


def test_kinematic_states_of_a_structure():
    """States whose rates depend on none of them: the twists of a chain (rates = speed
    differences); a state that depends on itself never, and of two that depend on each other one."""
    chain = np.zeros((5, 5), dtype=bool)
    chain[:2, 2:] = True  # twist rates from the speeds
    chain[2:, :] = True  # accelerations from everything
    assert kinematic_states(chain).tolist() == [0, 1]
    pair = np.array([[False, True, True], [True, False, True], [True, True, True]])
    assert kinematic_states(pair).size == 1
    assert kinematic_states(np.ones((1, 1), dtype=bool)).size == 0
