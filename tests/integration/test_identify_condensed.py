"""The Gauss–Newton pieces of identification by the condensed collocation Jacobian.

dw/dtheta (the collocation unknowns along the fitted parameters, on the constraint manifold)
solved by condensation (:mod:`enginedyn.solvers.condensation`) in identify's reduced Jacobian,
against the sparse LU (CSparse) of the assembled Jacobian G_w at the fitted solution: the rigid
idle engine, the levels, the load and the flywheel inertia fitted (the inertia checks that the
parameters are rebuilt from theta in the NLP's order).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from enginedyn import build_model, load_config, steady_state
from enginedyn.io.traces import validate_trace
from enginedyn.sensors import synthetic_trace
from enginedyn.solvers import identify, periodic

ROOT = Path(__file__).resolve().parents[2]
INERTIA = "load.flywheel_inertia"


def test_reduced_jacobian_solve_equals_the_sparse_lu():
    config = load_config(ROOT / "configs" / "four_cylinder_rigid_idle.yaml")
    truth = build_model(config.with_overrides({"operating_point.misfire": [0.3, 0.1, 0.5, 0.2]}))
    trace = validate_trace(synthetic_trace(steady_state(truth), cycles=2, noise_rel=1e-3, tooth_error_deg=0.05, seed=1))
    model = build_model(config)
    estimate = identify.identify_misfire(model, trace, tooth_error_deg=0.05, fit=[INERTIA])
    start = estimate.fit_solution
    solver = periodic.steady_solver(model)
    free = tuple(identify.fit_keys(model, [INERTIA], reserved=identify.reserved_keys(model, model.p0)))
    pmap = identify.parameter_map(model, model.p0, free)
    data = identify.TraceData.from_trace(trace)
    nlp = identify._identify_nlp(solver, model.p0.size, pmap.scale.size, data, start.mesh, True, False)  # the fit's
    q = nlp.parameters(data, estimate.noise_std, np.radians(0.05), pmap, start.scale, start.offset, start.mesh)
    _, dw = identify._reduced_jacobian(nlp, start.x, q)
    theta = start.x[nlp.n_w:nlp.n_w + nlp.n_theta] * pmap.scale
    p_nlp = np.concatenate([pmap.parameters(theta), start.scale, start.offset, start.mesh])
    _, g_w = solver.colloc.nlp_functions(model.p0.size)["jac_g"](start.x[:nlp.n_w], p_nlp)
    ref = -np.asarray(ca.solve(g_w, ca.densify(nlp.jacobians(start.x, q)[0]), "csparse"))
    assert dw.shape == (nlp.n_w, 6)
    assert np.max(np.abs(dw - ref)) <= 1e-10 * np.max(np.abs(ref))
