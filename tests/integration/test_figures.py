"""`enginedyn figures --fast`: every figure of the paper is written, with the numbers that matter.

One run of all figures (fast mode: coarse mesh, few continuation points) into a temporary
directory, shared by the tests below; then checks of the files and of published or structural
values: the peak pressures of Fig. 3 (closed form p3, docs/model.md section 2), three coexisting motions at one
p_eff on the Fig. 4 branch and their multiple-scales predictions (Fig. 5), the rigid engine's
mean speed depending on the total misfire only (Fig. 11) and the flexible one's depending on its
distribution (Fig. 12); and that no legend covers a tick label of its figure.
"""

import csv
import json

import numpy as np
import pytest

import enginedyn
from enginedyn.analysis.multiple_scales import slow_flow
from enginedyn.cli import main
from enginedyn import figures
from enginedyn.figures import FIG5_P_EFF, FIGURES
from enginedyn.models.linearized import linearize

from tests.cli_helpers import one_line
from tests.configs import raw_config

# rad/s: the stable crossings of 1.4 bar by the Fig. 4 branch (normal mode, linear between its points)
FIG5_BRANCH_CROSSINGS = (471.7613, 913.5691, 1366.5067)


def _legend_overlaps(fig) -> list[str]:
    """Tick labels (of any axes of ``fig``, inside its view limits) that a legend's box overlaps."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = [ax.get_legend().get_window_extent(renderer) for ax in fig.axes if ax.get_legend() is not None]
    covered = []
    for ax in fig.axes:
        for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            lo, hi = sorted(limits)
            for tick in axis.get_major_ticks():
                label = tick.label1
                if lo <= tick.get_loc() <= hi and label.get_visible() and label.get_text():
                    extent = label.get_window_extent(renderer)
                    covered += [label.get_text() for box in boxes if box.overlaps(extent)]
    return covered


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    save, overlaps = figures._save, {}

    def checked_save(fig, path):
        overlaps[path.name] = _legend_overlaps(fig)
        return save(fig, path)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(figures, "_save", checked_save)
        assert main(["figures", "--fast", "--out", str(out)]) == 0
    return out, json.loads((out / "figures.json").read_text()), overlaps


def _column(path, name):
    with open(path, newline="") as fh:
        return np.array([float(row[name]) for row in csv.DictReader(fh)])


def test_every_figure_writes_png_and_csv(made):
    out, summary, _ = made
    assert list(summary) == list(FIGURES)
    for name, entry in summary.items():
        files = entry["files"]
        assert any(f.endswith(".png") for f in files) and any(f.endswith(".csv") for f in files), name
        for f in files:
            assert (out / f).stat().st_size > 0, f
        assert entry["fast"] is True


def test_no_legend_covers_a_tick_label(made):
    overlaps = made[2]
    assert {"fig9_parameter_study.png", "fig11.png", "fig12.png"} <= set(overlaps)
    assert {name: labels for name, labels in overlaps.items() if labels} == {}


def test_fig3_peak_pressures(made):
    out, summary, _ = made
    # p3 = p_a r_c^k + p_eff (r_c - 1)(k - 1)/(1 - r_c^(1 - k)), r_c = 10, k = 1.3
    assert _column(out / "fig3.csv", "pressure_bar_peff_5").max() == pytest.approx(47.0169, abs=1e-4)
    assert _column(out / "fig3.csv", "pressure_bar_peff_10").max() == pytest.approx(74.0811, abs=1e-4)
    assert summary["fig3"]["numbers"]["peak_pressure_bar_peff_10"] == pytest.approx(74.0811, abs=1e-4)


def test_fig5_three_motions_on_the_fig4_branch(made):
    n = made[1]["fig5"]["numbers"]
    assert n["ms_motions"] == 5 and n["ms_stable_motions"] == 3  # (26): two unstable between them
    speeds = np.array([n[f"nonlinear_mean_speed_{k}"] for k in (1, 2, 3)])
    assert all(n[f"nonlinear_stable_{k}"] == 1 for k in (1, 2, 3))
    assert np.all(np.diff(speeds) > 100.0)  # distinct motions: 2 eps omega0 apart and more
    # the polished end states are points of the branch (to its linear interpolation, < 0.01 rad/s)
    np.testing.assert_allclose(speeds, FIG5_BRANCH_CROSSINGS, atol=0.01)


def test_fig5_multiple_scales_predicts_both_models(made):
    n = made[1]["fig5"]["numbers"]
    linear = linearize(enginedyn.load_config(raw_config("fig4_two_dof_eps005.yaml")))
    sigma = lambda speed: (speed / linear.omega0 - 1) / linear.epsilon  # noqa: E731
    for k in (1, 2, 3):
        # the slow flow's amplitude at the linearized model's own speed, to first order (2 %)
        a, _ = slow_flow(linear, n[f"reduced_mean_speed_{k}"], FIG5_P_EFF).constant_solution()
        assert n[f"reduced_twist_order1_{k}"] == pytest.approx((1 + linear.ratio) * a, rel=0.02)
        # mean speeds: sigma to O(eps) near omega ~ 1 (motion 2); beyond the scaling of (20) at
        # sigma = -10.8 and 7.8 (omega ~ 0.46 and 1.39) the first-order speed is off by up to 0.5
        tolerance = 2 * linear.epsilon if k == 2 else 0.6
        for model in ("reduced", "nonlinear"):
            assert abs(sigma(n[f"{model}_mean_speed_{k}"]) - n[f"ms_sigma_{k}"]) < tolerance, (model, k)
    # the linearized model with (26) follows the nonlinear one: speeds within 0.5 % below the top
    # motion, whose p_eff(speed) is nearly flat; the resonant twist orders within 2 %
    for k in (1, 2):
        assert n[f"reduced_mean_speed_{k}"] == pytest.approx(n[f"nonlinear_mean_speed_{k}"], rel=0.005)
    assert n["reduced_twist_order2_1"] == pytest.approx(n["nonlinear_twist_order2_1"], rel=0.02)  # omega ~ 1/2
    assert n["reduced_twist_order1_2"] == pytest.approx(n["nonlinear_twist_order1_2"], rel=0.02)  # omega ~ 1


def test_sommerfeld_region_fold_curves_meet_the_folds_of_a_sweep(made):
    out, summary, _ = made
    n = summary["sommerfeld_region"]["numbers"]
    sweeps = {name: _column(out / "sommerfeld_region_sweeps.csv", name) for name in ("panel", "value2", "fold_p_eff")}
    for panel, (key, _, _, _, (lo, _)) in figures.REGION_PANELS.items():
        # the independent sweep in p_eff at the lower end of the range, where both fold curves end
        # exactly: its two folds (located as the turns of p_eff) lie on them in p_eff to 1e-6
        assert n[f"{panel}_sweep_folds_on_the_curves"] == 2 and n[f"{panel}_sweep_folds_of_other_pairs"] == 0, key
        assert n[f"{panel}_max_relative_distance_sweep_fold_to_curve"] < 1e-6, key
        assert np.all(sweeps["value2"][sweeps["panel"] == ord(panel) - ord("a")] == lo)
        # between its folds two stable steady states and an unstable one
        assert n[f"{panel}_sweeps_bistable"] == 1
    # the fold of the upper strand moves down with a softer or less damped shaft
    assert n["a_fold_curve_min_p_eff_bar"] < 5.55 and n["b_fold_curve_min_p_eff_bar"] < 5.55


def test_fig8a_minimum_p_eff_and_energy_balance(made):
    numbers = made[1]["fig8a"]["numbers"]
    # beta0 = (r_w/n) m g mu_r and the energy balance p_min V_d N/(4 pi) = beta0
    beta0 = 0.30 / (1.29 * 4.1) * 1275 * 9.81 * 0.013
    v_d = 2 * 0.040 * np.pi * 0.080**2 / 4
    assert numbers["minimum_p_eff_energy_balance_bar"] == pytest.approx(np.pi * beta0 / v_d / 1e5, rel=1e-12)
    assert numbers["max_relative_difference_exact_constant"] < 1e-5  # the inertia barely moves the mean speed
    assert numbers["max_relative_difference_energy_balance_exact"] < 1e-5


def test_fig8_inertia_changes_the_fluctuation_not_the_mean(made):
    c = made[1]["fig8c"]["numbers"]
    assert c["loaded_exact_mean_speed"] == pytest.approx(c["loaded_constant_mean_speed"], rel=1e-6)
    assert c["loaded_exact_speed_peak_to_peak"] > 2 * c["loaded_constant_speed_peak_to_peak"]
    b = made[1]["fig8b"]["numbers"]
    assert b["idle_exact_acceleration_peak_to_peak"] > 3 * b["loaded_exact_acceleration_peak_to_peak"]


def test_fig11_rigid_mean_speed_depends_on_total_misfire_only(made):
    n = made[1]["fig11"]["numbers"]
    for j in (2, 3, 4):
        assert n[f"cylinder{j}_relative_to_cylinder1"] == pytest.approx(0.0, abs=1e-9)
        assert n[f"cylinder{j}_max_deviation_from_shifted_cylinder1"] < 1e-6  # a phase shift of cylinder 1's signal
    assert n["half_13_relative_to_cylinder1"] == pytest.approx(0.0, abs=1e-6)
    assert n["quarter_all_relative_to_cylinder1"] == pytest.approx(0.0, abs=1e-6)
    assert n["half_all_mean_speed"] < 0.8 * n["cylinder1_mean_speed"]  # twice the total misfire


def test_fig12_flexible_mean_speed_depends_on_the_distribution(made):
    n = made[1]["fig12"]["numbers"]
    assert abs(n["half_13_relative_to_cylinder1"]) > 2e-5
    assert abs(n["quarter_all_relative_to_cylinder1"]) > 2e-5
    assert abs(n["cylinder4_relative_to_cylinder1"]) > 2e-5
    assert n["healthy_rigid_minus_flexible_mean_speed"] > 0  # the rigid engine runs slightly faster
    # at 8 bar the misfiring engine runs at the order-4 resonance of the first mode; at 10 bar away from
    # every first-mode resonance, where the distribution still moves the mean speed, ten times less
    assert n["nearest_order_8bar"] == 4 and abs(n["half_13_mean_speed"] / n["nearest_resonance_speed_8bar"] - 1) < 0.01
    assert abs(n["half_13_mean_speed_10bar"] / n["nearest_resonance_speed_10bar"] - 1) > 0.03
    spread = max(abs(n[f"cylinder{j}_relative_to_cylinder1_10bar"]) for j in (2, 3, 4))
    assert 1e-5 < spread < 0.2 * abs(n["cylinder4_relative_to_cylinder1"])


def test_fig10_lower_damping_larger_twist(made):
    n = made[1]["fig10"]["numbers"]
    assert n["b_zeta0"] < n["a_zeta0"]
    assert n["b_max_twist"] > n["a_max_twist"]
    # (c, d): the throw sections damped as a real crankshaft's damp the first mode 5 times as much
    # as in (a, b) and lower the twist
    for damped, paper in (("c", "a"), ("d", "b")):
        assert n[f"{damped}_zeta0"] == n[f"{paper}_zeta0"] and n[f"{damped}_zeta1"] > n[f"{paper}_zeta1"]
        assert n[f"{damped}_mode1_damping_ratio"] > 5 * n[f"{paper}_mode1_damping_ratio"]
        assert n[f"{damped}_max_twist"] < n[f"{paper}_max_twist"]


def test_bad_figure_name_is_one_line_exit_2(tmp_path, capsys):
    assert main(["figures", "--only", "fig3,fig99", "--out", str(tmp_path)]) == 2
    line = one_line(capsys.readouterr().err, "fig99", "fig8a", "fig12")
    assert "valid names" in line
    assert not (tmp_path / "fig3.png").exists()


def test_fig9_replot_from_stored_branches_gives_the_same_numbers(made, tmp_path):
    out, summary, _ = made
    assert figures.replot_parameter_study(out).numbers == pytest.approx(summary["fig9"]["numbers"], rel=1e-12)
    with pytest.raises(figures.InputError, match="fig9a_1.json"):
        figures.replot_parameter_study(tmp_path)
    with pytest.raises(figures.InputError, match="valid: a, b, c, d, e"):
        figures.replot_parameter_study(out, ["f"])
