"""Check the package's equations of motion against an independent numpy reference (docs/model.md sections 1-5).

The reference, ``tests/reference_model.py``, is written from docs/model.md alone. Here the package
models (``enginedyn.build_model``) are compared with it at random states for rigid and flexible
models with 1, 4 and 6 cylinders, misfire, explicit resisting torque, absolute damping and
constant inertia, and in two transients against ``scipy.integrate.solve_ivp``.
"""

from __future__ import annotations

import copy
import importlib.util
import math
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

import enginedyn
from enginedyn.solvers.simulate import DEFAULT_INITIAL_ANGLE, initial_state

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"

_spec = importlib.util.spec_from_file_location("reference_model", Path(__file__).resolve().parents[1] / "reference_model.py")
reference_model = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reference_model)
ReferenceModel = reference_model.ReferenceModel

RTOL = 1e-10
N_STATES = 20


def _base(kind: str) -> dict:
    name = "four_cylinder_rigid.yaml" if kind == "rigid" else "four_cylinder_flexible.yaml"
    with open(CONFIGS / name) as fh:
        return yaml.safe_load(fh)


def _resisting(cfg: dict, constant=15.0, linear=0.03, quadratic=2.0e-4, inertia=0.4) -> None:
    cfg["load"].pop("vehicle", None)
    cfg["load"]["resisting_torque"] = {"constant": constant, "linear": linear, "quadratic": quadratic, "inertia": inertia}


def _case(name: str) -> dict:
    """Raw (unvalidated) config dicts for the comparison cases."""
    if name == "rigid-1-misfire":
        c = _base("rigid")
        c["engine"]["firing_order"] = [1]
        c["operating_point"]["misfire"] = [0.3]
    elif name == "rigid-4-misfire":
        c = _base("rigid")
        c["operating_point"]["misfire"] = [0.0, 0.3, 1.0, 0.0]
        c["load"]["vehicle"]["grade"] = 0.05
        c["load"]["vehicle"]["gravity"] = 9.80665
    elif name == "rigid-6-resisting":
        c = _base("rigid")
        c["engine"]["firing_order"] = [1, 5, 3, 6, 2, 4]
        c["operating_point"]["misfire"] = [0.0, 0.0, 0.3, 0.0, 1.0, 0.5]
        _resisting(c)
    elif name == "rigid-4-constant-inertia":
        c = _base("rigid")
        c["inertia"] = "constant"
        c["operating_point"].pop("misfire")  # absent = no misfire
    elif name == "rigid-4-firing-angles":
        c = _base("rigid")
        c["engine"].pop("firing_order")
        c["engine"]["firing_angles_deg"] = [0.0, 90.0, 360.0, 450.0]  # uneven V-type firing
        c["operating_point"]["misfire"] = [0.0, 0.0, 0.0, 1.0]
    elif name == "flexible-1-resisting":
        c = _base("flexible")
        c["engine"]["firing_order"] = [1]
        c["crankshaft"].pop("throw_stiffness")
        c["crankshaft"].pop("throw_damping_ratio")
        c["crankshaft"]["output_stiffness"] = 1.0e4
        c["crankshaft"]["output_damping_ratio"] = 0.01
        c["operating_point"]["misfire"] = [0.3]
        _resisting(c, constant=2.0, linear=0.02, quadratic=1e-5, inertia=0.15)
    elif name == "flexible-4-misfire":
        c = _base("flexible")
        c["operating_point"]["misfire"] = [1.0, 0.0, 0.3, 0.0]
    elif name == "flexible-4-absolute-damping":
        c = _base("flexible")
        cs = c["crankshaft"]
        cs.pop("throw_damping_ratio")
        cs.pop("output_damping_ratio")
        cs["throw_damping"] = 0.7
        cs["output_damping"] = 1.3
        c["operating_point"]["misfire"] = [0.0, 0.5, 0.0, 0.3]
    elif name == "flexible-4-constant-inertia":
        c = _base("flexible")
        c["inertia"] = "constant"
        c["operating_point"]["misfire"] = [0.0, 0.0, 1.0, 0.0]
        _resisting(c)
    elif name == "flexible-6-misfire":
        c = _base("flexible")
        c["engine"]["firing_order"] = [1, 5, 3, 6, 2, 4]
        c["operating_point"]["misfire"] = [0.3, 0.0, 0.0, 1.0, 0.0, 0.0]
        c["load"]["vehicle"]["grade"] = -0.02
    else:  # pragma: no cover
        raise KeyError(name)
    return c


CASES = [
    "rigid-1-misfire",
    "rigid-4-misfire",
    "rigid-6-resisting",
    "rigid-4-constant-inertia",
    "rigid-4-firing-angles",
    "flexible-1-resisting",
    "flexible-4-misfire",
    "flexible-4-absolute-damping",
    "flexible-4-constant-inertia",
    "flexible-6-misfire",
]


def _build(raw: dict):
    config = enginedyn.load_config(copy.deepcopy(raw))
    model = enginedyn.build_model(config)
    ref = ReferenceModel(config.to_dict())
    return config, model, ref


def _random_states(ref: ReferenceModel, rng: np.random.Generator, n: int = N_STATES) -> list[np.ndarray]:
    """Angles uniform over several cycles incl. negative, speeds 50..700 rad/s, small twists."""
    states = []
    for _ in range(n):
        theta = rng.uniform(-3 * 4 * math.pi, 5 * 4 * math.pi)
        speed = rng.uniform(50.0, 700.0)
        if ref.nq == 1:
            states.append(np.array([theta, speed]))
        else:
            angles = theta + rng.uniform(-1e-3, 1e-3, ref.nq)
            speeds = speed + rng.uniform(-5.0, 5.0, ref.nq)
            states.append(np.concatenate([angles, speeds]))
    return states


def _assert_rhs_close(got: np.ndarray, want: np.ndarray, nq: int, label: str) -> None:
    got = np.asarray(got, dtype=float).ravel()
    assert got.shape == want.shape, label
    # velocity rows: d(angle)/dt = speed, exactly
    np.testing.assert_allclose(got[:nq], want[:nq], rtol=1e-14, atol=0, err_msg=label)
    acc_got, acc_want = got[nq:], want[nq:]
    scale = max(float(np.max(np.abs(acc_want))), 1.0)  # typical magnitude at this state
    tol = RTOL * np.maximum(np.abs(acc_want), scale)
    err = np.abs(acc_got - acc_want)
    assert np.all(err <= tol), f"{label}: accelerations differ: package {acc_got}, reference {acc_want}, |diff| {err}"


# ---------------------------------------------------------------------------------------------
# the reference itself against statements of docs/model.md that do not involve the package


def test_reference_dIE_matches_finite_differences():
    ref = ReferenceModel(enginedyn.load_config(_base("rigid")).to_dict())
    a = np.linspace(-7.0, 7.0, 301)
    h = 1e-5
    fd = (ref.I_E_exact(a + h) - ref.I_E_exact(a - h)) / (2 * h)
    np.testing.assert_allclose(ref.dI_E_exact(a), fd, rtol=0, atol=1e-9 * ref.I0)
    # and the mean-inertia approximation is close to the exact curve
    approx = ref.I0 * (1 - ref.eps * np.cos(2 * a))
    assert np.max(np.abs(ref.I_E_exact(a) - approx)) < 0.1 * ref.I0


def test_reference_cycle_numbers():
    cfg = enginedyn.load_config(_base("rigid")).to_dict()
    ref = ReferenceModel(cfg)
    assert ref.peak_pressure(10e5) / 1e5 == pytest.approx(74, abs=1)
    assert ref.peak_pressure(5e5) / 1e5 == pytest.approx(47, abs=1)
    np.testing.assert_allclose(ref.phi, [0, 3 * math.pi, math.pi, 2 * math.pi], atol=1e-15)
    np.testing.assert_allclose(ref.psi, [0, math.pi, math.pi, 0], atol=1e-15)
    # mean of M_D over 4 pi is p_eff V_d / (4 pi): integrate each stroke separately (kinks at TDC/BDC)
    from scipy.integrate import quad

    p3 = ref.peak_pressure(ref.p_eff)
    work = sum(
        quad(lambda b: float(ref.single_torque(b, b, p3)), s * math.pi, (s + 1) * math.pi, epsabs=1e-10, epsrel=1e-13)[0]
        for s in range(4)
    )
    assert work / (4 * math.pi) == pytest.approx(ref.p_eff * ref.Vd / (4 * math.pi), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# package vs reference


@pytest.mark.parametrize("case", CASES)
def test_rhs_matches_reference(case):
    config, model, ref = _build(_case(case))
    assert model.kind == ref.kind
    assert model.nx == ref.nx and model.nq == ref.nq
    assert tuple(model.state_names) == ref.state_names
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    for i, x in enumerate(_random_states(ref, rng)):
        _assert_rhs_close(model.evaluate_rhs(x), ref.rhs(0.0, x), ref.nq, f"{case} state {i} x={x}")


@pytest.mark.parametrize("case", ["rigid-4-misfire", "flexible-4-misfire", "flexible-1-resisting"])
def test_model_interface(case):
    config, model, ref = _build(_case(case))
    names = list(model.parameter_names)
    p0 = np.asarray(model.p0, dtype=float).ravel()
    assert len(names) == p0.size and len(set(names)) == len(names)
    assert all(isinstance(n, str) for n in names)
    if ref.kind == "rigid":
        assert tuple(model.state_names) == ("theta", "omega")
    else:
        n = ref.N
        assert tuple(model.state_names) == tuple(
            [f"theta_{j}" for j in range(1, n + 1)] + ["psi"] + [f"omega_{j}" for j in range(1, n + 1)] + ["omega_L"]
        )
    # the named parameters carry the config values (dotted keys; misfire.j is 1-based)
    flat = config.to_dict()
    for name, value in zip(names, p0):
        node = flat
        for part in name.split("."):
            if isinstance(node, list):
                node = node[int(part) - 1]
            elif isinstance(node, dict) and part in node:
                node = node[part]
            else:
                node = None
                break
        if isinstance(node, (int, float)) and not isinstance(node, bool):
            assert value == pytest.approx(float(node), rel=1e-15, abs=0), name
    # explicit p0 gives the same rhs as the default
    x = _random_states(ref, np.random.default_rng(1), 1)[0]
    np.testing.assert_array_equal(np.asarray(model.evaluate_rhs(x, p0)).ravel(), np.asarray(model.evaluate_rhs(x)).ravel())


def _set_dotted(cfg: dict, key: str, value: float) -> None:
    parts = key.split(".")
    node = cfg
    for part in parts[:-1]:
        node = node[part]
    if isinstance(node.get(parts[-1]), list):
        raise AssertionError(key)
    node[parts[-1]] = value


@pytest.mark.parametrize(
    "case,changes",
    [
        (
            "rigid-4-misfire",
            {
                "operating_point.mean_effective_pressure": 5.5e5,
                "operating_point.misfire.2": 0.7,
                "engine.crank_inertia": 4.0e-3,
                "load.vehicle.mass": 1500.0,
                "engine.rod_length": 0.14,
            },
        ),
        (
            "flexible-4-misfire",
            {
                "operating_point.misfire.4": 0.25,
                "crankshaft.throw_stiffness": 2.0e5,
                "crankshaft.output_damping_ratio": 0.02,
                "engine.piston_mass": 0.5,
                "load.flywheel_inertia": 0.2,
            },
        ),
    ],
)
def test_rhs_with_modified_parameters(case, changes):
    """evaluate_rhs(x, p) with edited p equals the reference built from the edited config."""
    raw = _case(case)
    config, model, _ = _build(raw)
    p = np.asarray(model.p0, dtype=float).ravel().copy()
    names = list(model.parameter_names)
    edited = copy.deepcopy(raw)
    for key, value in changes.items():
        p[names.index(key)] = value
        if key.startswith("operating_point.misfire."):
            edited["operating_point"]["misfire"][int(key.rsplit(".", 1)[1]) - 1] = value
        else:
            _set_dotted(edited, key, value)
    ref = ReferenceModel(enginedyn.load_config(edited).to_dict())
    rng = np.random.default_rng(7)
    for i, x in enumerate(_random_states(ref, rng, 8)):
        _assert_rhs_close(model.evaluate_rhs(x, p), ref.rhs(0.0, x), ref.nq, f"{case} (edited p) state {i}")


# ---------------------------------------------------------------------------------------------
# transients


@pytest.mark.parametrize(
    "kind,duration,method",
    [("rigid", 0.5, "DOP853"), ("flexible", 0.1, "DOP853")],
)
def test_transient_matches_solve_ivp(kind, duration, method):
    from scipy.integrate import solve_ivp

    raw = _base(kind)
    config, model, ref = _build(raw)
    speed = 300.0
    result = enginedyn.simulate(config, duration, initial_speed=speed, progress=False)
    t = np.asarray(result.t)
    assert t[0] == 0.0 and t[-1] == pytest.approx(duration, rel=1e-12)
    assert set(result.states) == set(model.state_names)

    x0 = initial_state(model, speed, DEFAULT_INITIAL_ANGLE)
    np.testing.assert_array_equal([result.states[n][0] for n in model.state_names], x0)
    sol = solve_ivp(ref.rhs, (0.0, t[-1]), x0, method=method, rtol=1e-11, atol=1e-9, t_eval=t)
    assert sol.success, sol.message
    for i, name in enumerate(model.state_names):
        got = np.asarray(result.states[name])
        want = sol.y[i]
        if i < model.nq:  # angles: absolute error relative to the angle travelled
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * (abs(want[-1] - want[0]) + 1.0), err_msg=name)
        else:  # speeds
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * speed, err_msg=name)
    ref_speed = model.state_names[-1]
    assert result.states[ref_speed][-1] == pytest.approx(sol.y[-1, -1], rel=1e-6)
