"""Sensitivities by AD through the collocation solution (docs/sensitivity.md), checked by
finite differences of independent steady solves.

Each derivative is compared with Richardson-extrapolated central differences of four steady
solves (steps ±h/2, ±h with h = 2e-3 of the value, or 2e-5 where the value is 0): error O(h^4).
Where an output is an extreme reached at several equal peaks (the healthy engine is symmetric)
and the parameter separates them, the output has a kink: the derivative for an increase is
checked against a one-sided second-order difference forward, the reported left derivative
against one backward, and the two must differ.

The comparison is in elasticity units, relative to max(|elasticity|, 1e-3): below that the
differences of solves converged to 1e-13 cannot resolve the derivative to 1e-4.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from enginedyn import InputError, build_model, load_config, sensitivity, steady_state
from tests.cli_helpers import one_line, run_cli

ROOT = Path(__file__).resolve().parents[2]
RIGID = ROOT / "configs" / "four_cylinder_rigid.yaml"
FLEXIBLE = ROOT / "configs" / "four_cylinder_flexible.yaml"
RTOL = 1e-4
FLOOR = 1e-3  # elasticity below which the finite differences are noise-limited


def _finite_differences(model, orbit, result):
    """Worst relative disagreement of AD and finite differences over every output and parameter."""
    rows = []
    p_all = model.parameters()
    for key in model.parameter_names:
        p0 = p_all[model.parameter_index(key)]
        h = 2e-3 * abs(p0) if p0 != 0 else 2e-5
        solves = {m: steady_state(model, parameters={key: p0 + m * h / 2}, guess=orbit) for m in (-2, -1, 1, 2)}
        for name, y0 in result.values.items():
            f = {m: getattr(o, name) for m, o in solves.items()}
            if key in result.left_derivatives.get(name, {}):
                checks = [(result.derivatives[name][key], (-3 * y0 + 4 * f[1] - f[2]) / h),
                          (result.left_derivatives[name][key], (3 * y0 - 4 * f[-1] + f[-2]) / h)]
            else:
                d_h, d_half = (f[2] - f[-2]) / (2 * h), (f[1] - f[-1]) / h
                checks = [(result.derivatives[name][key], (4 * d_half - d_h) / 3)]
            for ad, fd in checks:
                unit = max(abs(p0), h) / abs(y0)  # derivative -> elasticity
                rows.append((abs(ad - fd) * unit / max(abs(fd) * unit, FLOOR), key, name, ad, fd))
    return max(rows)


@pytest.mark.parametrize("path, outputs, n_params", [
    (RIGID, "mean_speed,period,speed_min,speed_max,cyclic_irregularity", 34),
    (FLEXIBLE, "mean_speed,speed_min,speed_max,cyclic_irregularity,twist_max", 38),
])
def test_derivatives_agree_with_finite_differences(path, outputs, n_params):
    model = build_model(load_config(path))
    orbit = steady_state(model)
    result = sensitivity(model, orbit=orbit, outputs=outputs)
    assert all(len(d) == len(model.parameter_names) == n_params for d in result.derivatives.values())
    worst = _finite_differences(model, orbit, result)
    assert worst[0] < RTOL, worst


def test_misfire_of_a_healthy_engine_is_a_one_sided_derivative():
    """The four equal speed peaks of the healthy rigid engine: a misfire of cylinder 1 lowers one
    of them more than the others, so speed_min, speed_max and their difference have a kink at 0."""
    model = build_model(load_config(RIGID))
    result = sensitivity(model, outputs="speed_min,speed_max,mean_speed", keys="operating_point.misfire.1")
    key = "operating_point.misfire.1"
    for name in ("speed_min", "speed_max"):
        right, left = result.derivatives[name][key], result.left_derivatives[name][key]
        assert abs(right - left) > 0.02, (name, right, left)
    assert "mean_speed" not in result.left_derivatives  # the period is smooth in the misfire


def test_mean_speed_derivatives_follow_the_drive_ratio():
    """n = n_t n_f and r_w / n enter the load (docs/model.md section 4) together: the gear ratio and the final
    drive have the same elasticity, and the wheel radius the opposite one, up to the inertia
    terms (I_d / n_t^2, I_w / n^2, m r_w^2 / n^2) which the mean speed barely feels."""
    result = sensitivity(load_config(RIGID), outputs="mean_speed")
    e = result.elasticities("mean_speed")
    gear, final, wheel = e["load.vehicle.gear_ratio"], e["load.vehicle.final_drive"], e["load.vehicle.wheel_radius"]
    assert gear == pytest.approx(final, rel=1e-6)
    assert wheel == pytest.approx(-gear, rel=1e-3)
    assert 0.5 < gear < 1.0


def test_bad_selection_is_an_input_error():
    config = load_config(RIGID)
    with pytest.raises(InputError, match="did you mean 'operating_point.mean_effective_pressure'"):
        sensitivity(config, keys="operating_point.mean_effective_presure")
    with pytest.raises(InputError, match="twist_max needs a flexible model"):
        sensitivity(config, outputs="twist_max")
    with pytest.raises(InputError, match="unknown output 'speed'"):
        sensitivity(config, outputs="speed")


def test_cli_writes_the_spec_result(tmp_path):
    out, plot = tmp_path / "s.json", tmp_path / "tornado.png"
    proc = run_cli(["sensitivity", str(RIGID), "--params", "operating_point.mean_effective_pressure,load.damping",
                    "--json", str(out), "--plot", str(plot)])
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert list(data) == ["mean_speed", "cyclic_irregularity", "speed_min"]
    entry = data["mean_speed"]
    assert set(entry) >= {"value", "derivatives", "elasticities"}
    assert set(entry["derivatives"]) == {"operating_point.mean_effective_pressure", "load.damping"}
    p_eff = 8e5
    assert entry["elasticities"]["operating_point.mean_effective_pressure"] == pytest.approx(
        p_eff / entry["value"] * entry["derivatives"]["operating_point.mean_effective_pressure"], rel=1e-12)
    assert "operating_point.mean_effective_pressure" in proc.stdout and plot.stat().st_size > 10_000


@pytest.mark.parametrize("args, expect", [
    (["--params", "engine.bor"], "did you mean 'engine.bore'"),
    (["--outputs", "twist_max"], "twist_max needs a flexible model"),
    (["--top", "0"], "--top"),
])
def test_cli_bad_arguments_exit_2(args, expect):
    proc = run_cli(["sensitivity", str(RIGID), *args])
    assert proc.returncode == 2
    one_line(proc.stderr, expect)


def test_cli_no_steady_state_exits_3():
    proc = run_cli(["sensitivity", str(RIGID), "--set", "operating_point.mean_effective_pressure=0.5 bar"])
    assert proc.returncode == 3
    one_line(proc.stderr, "no rotating steady state")


def test_branch_points_carry_their_sensitivities(tmp_path):
    """`sweep --sensitivity`: the derivative stored with a branch point equals that of an
    independent steady solve at the point's p_eff, and the CSV has its column."""
    csv_path = tmp_path / "b.csv"
    proc = run_cli(["sweep", str(RIGID), "--param", "operating_point.mean_effective_pressure", "--start", "2 bar",
                    "--stop", "3 bar", "--max-points", "12", "--sensitivity", "mean_speed",
                    "--sensitivity-params", "load.damping", "--json", str(tmp_path / "b.json"), "--csv", str(csv_path),
                    "--no-progress"])
    assert proc.returncode == 0, proc.stderr
    points = json.loads((tmp_path / "b.json").read_text())["points"]
    point = points[len(points) // 2]
    direct = sensitivity(load_config(RIGID), outputs="mean_speed", keys="load.damping",
                         parameters={"operating_point.mean_effective_pressure": point["value"]})
    assert point["sensitivity"]["mean_speed"]["load.damping"] == pytest.approx(
        direct.derivatives["mean_speed"]["load.damping"], rel=1e-7)
    assert "d_mean_speed/d_load.damping" in csv_path.read_text().splitlines()[0]
