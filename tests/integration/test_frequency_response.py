"""Fig. 4 near omega ~ 1: multiple scales with (26) follows the nonlinear model, with (19) it does not.

The nonlinear branch is a continuation in p_eff of the 2-DOF model (Eqs. 4, 5, exact I_E) from
2 bar on the resonance's lower flank, over its fold at the peak. Recorded numbers
(configs/fig4_two_dof_eps005.yaml): nonlinear fold at p_eff = 3.122 bar, sigma = -0.080, peak
twist 0.1234 rad; (26): fold 3.174 bar at sigma = -0.101, peak 0.1248 rad; (19): peak 0.1104 rad
at p_eff = 0.933 bar and no fold.
"""

import numpy as np
import pytest

import enginedyn
from enginedyn.analysis.frequency_response import constant_coefficient_curve, multiple_scales_curve, nonlinear_curve
from enginedyn.models.linearized import linearize
from tests.configs import raw_config

P_EFF = "operating_point.mean_effective_pressure"


@pytest.fixture(scope="module")
def curves():
    config = enginedyn.load_config(raw_config("fig4_two_dof_eps005.yaml"), {P_EFF: 2.0e5})
    model = enginedyn.build_model(config)
    # start on the lower flank of the resonance (sigma ~ -0.96), not on the cold start's high-speed state
    history = enginedyn.simulate(model, 0.1, initial_speed=955.0, progress=False)
    branch = enginedyn.continuation(model, P_EFF, 2.0e5, 3.4e5, guess=history, max_points=40, progress=False)
    linear = linearize(config)
    sigmas = np.linspace(-1.0, 1.0, 2001)
    return {"branch": branch, 1: multiple_scales_curve(linear, sigmas, "19"), 2: nonlinear_curve(linear, branch),
            3: constant_coefficient_curve(linear, sigmas), 4: multiple_scales_curve(linear, sigmas, "26")}


def test_nonlinear_branch_folds_at_the_resonance_peak(curves):
    folds = [s for s in curves["branch"].special_points if s.type == "fold"]
    assert len(folds) == 1
    assert folds[0].value == pytest.approx(3.122e5, rel=2e-3)
    nl = curves[2].peak()
    assert nl["twist_amplitude"] == pytest.approx(0.1234, rel=5e-3)
    assert nl["sigma"] == pytest.approx(-0.10, abs=0.05)
    assert curves[2].stable[0] and not curves[2].stable[-1]  # stable below the fold, unstable after it


def test_multiple_scales_with_26_agrees_with_the_nonlinear_branch(curves):
    nl, ms = curves[2].peak(), curves[4].peak()
    assert ms["twist_amplitude"] == pytest.approx(nl["twist_amplitude"], rel=0.02)
    assert ms["sigma"] == pytest.approx(nl["sigma"], abs=0.05)
    fold_nl = curves[2].p_eff.max()
    fold_ms = curves[4].p_eff.max()
    assert fold_ms == pytest.approx(fold_nl, rel=0.025)
    # along the stable lower flank the two agree point by point
    flank = (curves[2].sigma < -0.3) & curves[2].stable
    twist_ms = np.interp(curves[2].sigma[flank], curves[4].sigma, curves[4].twist_amplitude)
    np.testing.assert_allclose(twist_ms, curves[2].twist_amplitude[flank], rtol=0.03)


def test_multiple_scales_with_19_misses_the_peak_and_the_pressure(curves):
    nl, ms = curves[2].peak(), curves[1].peak()
    assert ms["twist_amplitude"] < 0.92 * nl["twist_amplitude"]  # 0.1104 vs 0.1234 rad: 10 % low
    assert ms["p_eff"] < 0.35 * nl["p_eff"]  # 0.93 vs 3.12 bar at the peak
    assert np.all(np.diff(curves[1].p_eff) > 0)  # no fold: no Sommerfeld effect


def test_constant_coefficient_model_is_worse(curves):
    # no parametric excitation and no odd-order inertia torque: a fifth of the peak
    assert curves[3].peak()["twist_amplitude"] < 0.25 * curves[2].peak()["twist_amplitude"]
