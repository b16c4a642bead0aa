"""The figure results quoted in docs/validation.md and docs/linear_analysis.md are those of
docs/figures/figures.json, to the printed digits.

``NUMBERS`` lists every quoted number that figures.json holds or that follows from its entries
(a ratio, a relative difference, a detuning): a phrase of the page with each such number in
braces, and per brace the value it rounds (``n(figure, key)`` an entry, or a derived value). The
phrase, braces removed, must occur in the page (whitespace collapsed), and each value must lie
within half a unit of the printed number's last digit. A number read off a CSV or from another
command is not listed; the page says where it comes from. A second test finds numbers of four or
more significant digits that equal a figures.json entry but lie outside every listed phrase, so
a newly quoted result does not escape the table.
"""

import json
import math
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
SUMMARY = json.loads((DOCS / "figures" / "figures.json").read_text())
NUMBER = r"[+−-]?\d+(?:\.\d+)?(?:e[+−-]?\d+)?"


def n(figure, key, scale=1.0):
    """The entry ``key`` of ``figure``'s numbers, times ``scale``."""
    return lambda s: scale * s[figure]["numbers"][key]


def pct(figure, a, b):
    """|a/b − 1| in percent."""
    return lambda s: 100.0 * abs(s[figure]["numbers"][a] / s[figure]["numbers"][b] - 1.0)


def ratio(figure, a, b):
    return lambda s: s[figure]["numbers"][a] / s[figure]["numbers"][b]


def rel(figure, a, b):
    """a/b − 1 (signed)."""
    return lambda s: s[figure]["numbers"][a] / s[figure]["numbers"][b] - 1.0


def sigma5(key):
    """Fig. 5 detuning σ = (Ω/ω0 − 1)/ε of the speed entry ``key``, with ε ω0 and ω0 from the
    multiple-scales motions 1 and 2 (Ω = ω0 + ε ω0 σ)."""
    def value(s):
        m = s["fig5"]["numbers"]
        eps_w0 = (m["ms_mean_speed_2"] - m["ms_mean_speed_1"]) / (m["ms_sigma_2"] - m["ms_sigma_1"])
        w0 = m["ms_mean_speed_1"] - eps_w0 * m["ms_sigma_1"]
        return (m[key] - w0) / eps_w0
    return value


def dsigma5(model, k):
    """σ of the periodic state of ``model`` minus that of multiple scales, motion ``k``."""
    return lambda s: sigma5(f"{model}_mean_speed_{k}")(s) - s["fig5"]["numbers"][f"ms_sigma_{k}"]


def rho_bar(s):
    """ρ̂ per bar of the Fig. 4 system."""
    return s["fig5"]["numbers"]["rho_hat"] / s["fig5"]["numbers"]["p_eff_bar"]


def cases12(reduce, suffix=""):
    """``reduce`` of |relative mean speed| over the one-cylinder's-worth misfires of Fig. 12 (at 8
    bar, or at 10 bar with ``suffix="_10bar"``)."""
    names = ("cylinder2", "cylinder3", "cylinder4", "half_13", "quarter_all")
    return lambda s: reduce(abs(s["fig12"]["numbers"][f"{c}_relative_to_cylinder1{suffix}"]) for c in names)


def fig9(reduce, key, panel="d"):
    """``reduce`` of ``key`` over the three k0 of Fig. 9d (or of ``panel``)."""
    return lambda s: reduce(s["fig9"]["numbers"][f"{panel}{i}_{key}"] for i in (1, 2, 3))


def spread9e(s):
    """The spread of Fig. 9e's mean speeds at 10 bar, (max − min)/min in percent."""
    speeds = [s["fig9"]["numbers"][f"e{i}_last_mean_speed"] for i in (1, 2, 3)]
    return 100 * (max(speeds) / min(speeds) - 1)


def deviation(figure, reduce=max):
    return lambda s: reduce(s[figure]["numbers"][f"cylinder{j}_max_deviation_from_shifted_cylinder1"] for j in (2, 3, 4))


def speed12(a, b):
    return lambda s: s["fig12"]["numbers"][f"{a}_mean_speed"] - s["fig12"]["numbers"][f"{b}_mean_speed"]


def _fig4_rows(figure):
    return [n(figure, f"curve{c}_{q}") for c in (1, 2, 3, 4) for q in ("peak_twist", "p_eff_at_peak_bar")]


V, L = "validation.md", "linear_analysis.md"
PEAK7 = [n("fig7", f"zeta0_{z}_peak_twist") for z in ("0.03", "0.05", "0.1")]
UNSTABLE_Z7 = [n("fig7", f"zeta0_{z}_unstable_points") for z in ("0.03", "0.05", "0.1")]
PEAK_D7 = [n("fig7", f"delta0_{d}_peak_twist") for d in ("0", "2e-06", "5e-06")]
UNSTABLE_D7 = [n("fig7", f"delta0_{d}_unstable_points") for d in ("0", "2e-06", "5e-06")]
PEFF7 = [n("fig7", f"zeta0_{z}_p_eff_at_peak_bar") for z in ("0.03", "0.05", "0.1")]
PEFF_D7 = [n("fig7", f"delta0_{d}_p_eff_at_peak_bar") for d in ("0", "2e-06", "5e-06")]
NL5 = [n("fig5", f"nonlinear_mean_speed_{k}") for k in (1, 2, 3)]
LIN5 = [n("fig5", f"reduced_mean_speed_{k}") for k in (1, 2, 3)]
EQ14_VS_NL5 = [pct("fig5", f"eq14_twist_order1_{k}", f"nonlinear_twist_order1_{k}") for k in (2, 3)]
LIN_VS_NL5 = [pct("fig5", f"reduced_mean_speed_{k}", f"nonlinear_mean_speed_{k}") for k in (1, 2, 3)]
RHO = "fig5_rho005"
RHO5 = [n(RHO, f"rho005_nonlinear_mean_speed_{k}") for k in (1, 2, 3)]
SOFT = "fig5_soft_coupling"


def _fig5_table_row(model, k):
    speed = {"ms": "ms_mean_speed", "reduced": "reduced_mean_speed", "eq14": "eq14_mean_speed",
             "nonlinear": "nonlinear_mean_speed"}[model]
    return [n("fig5", f"{speed}_{k}"), sigma5(f"{speed}_{k}"),
            n("fig5", f"{model}_twist_order1_{k}"), n("fig5", f"{model}_twist_order2_{k}")]


def _fig9_row(panel):
    return ([n("fig9", f"{panel}{i}_last_mean_speed") for i in (1, 2, 3)]
            + [n("fig9", f"{panel}{i}_last_elasticity") for i in (1, 2, 3)])


def _fig12_row(case):
    return [n("fig12", f"{case}_mean_speed"), n("fig12", f"{case}_relative_to_cylinder1")]


def _fig8e_row(bar):
    f = lambda key: n("fig8e", key)  # noqa: E731
    r = lambda system: ratio("fig8e", f"{system}_{bar}bar_fluctuation_exact", f"{system}_{bar}bar_fluctuation_constant")  # noqa: E731
    return [f(f"loaded_{bar}bar_mean_speed"), r("loaded"), f(f"idle_{bar}bar_mean_speed"), r("idle")]


def _fig8e_difference(bar):
    return lambda s: (s["fig8e"]["numbers"][f"loaded_{bar}bar_fluctuation_exact"]
                      - s["fig8e"]["numbers"][f"loaded_{bar}bar_fluctuation_constant"])


NUMBERS = [
    # docs/validation.md: introduction and summary
    (V, "add up to {203} minutes on two shared cores, {93} of them for **Fig. 9** ({5570} s, panel e alone",
     lambda s: sum(e["wall_time_s"] for e in s.values()) / 60, lambda s: s["fig9"]["wall_time_s"] / 60,
     lambda s: s["fig9"]["wall_time_s"]),
    (V, "its flexible branches have up to {1906} points)", fig9(max, "points")),
    (V, "stretched their wall times, {1825}, {601} and {1282} s, several-fold", lambda s: s["fig5"]["wall_time_s"],
     lambda s: s[RHO]["wall_time_s"], lambda s: s[SOFT]["wall_time_s"]),
    (V, "turn and {137} km/h at {669} rad/s, {6390} rpm)",  # gear ratio 1.29, final drive 4.1, wheel radius 0.30 m
     lambda s: s["fig8b"]["numbers"]["loaded_exact_mean_speed"] / (1.29 * 4.1) * 0.30 * 3.6,
     n("fig8b", "loaded_exact_mean_speed"), n("fig8b", "loaded_exact_mean_speed", 30 / math.pi)),
    (V, "idle at {170} rad/s it gives", n("fig8d", "idle_exact_mean_speed")),
    (V, "| {74.081} and {47.017} bar |", n("fig3", "peak_pressure_bar_peff_10"), n("fig3", "peak_pressure_bar_peff_5")),
    (V, "peak twist {0.1248} (26) vs {0.1234} rad (nonlinear)", n("fig4", "curve4_peak_twist"), n("fig4", "curve2_peak_twist")),
    (V, "{1.4} bar (ρ̂ = {0.395}): {471.8}, {913.6}, {1366.5} rad/s (nonlinear), "
        "{472.0}, {915.2}, {1406.0} (reduced with (26)); Eq. (14) at the speeds of (26) twists within {5.3} % and {9.6} % "
        "of the nonlinear model at the upper two, unbounded at the lowest; at the paper's ρ̂ = 0.05, with a lighter load, "
        "three stable motions at {247.90}, {268.65}, {319.06} rad/s (nonlinear, superharmonics of orders 4 and 3.5); "
        "soft coupling: ramps of {0.0005} bar/s up and down draw the hysteresis loop of the folds at {5.551} and "
        "{5.858} bar, jumping at {5.934} and {5.459} bar and settling on the steady states",
     n("fig5", "p_eff_bar"), n("fig5", "rho_hat"), *NL5, *LIN5, *EQ14_VS_NL5, *RHO5,
     n(SOFT, "ramp_rate_bar_per_s"), n(SOFT, "fold_lower_p_eff_bar"), n(SOFT, "fold_upper_p_eff_bar"),
     n(SOFT, "up_jump_p_eff_bar"), n(SOFT, "down_jump_p_eff_bar")),
    (V, "agreement with the nonlinear model (reduced: {0.05} %, {0.18} %, {2.9} % in speed)", *LIN_VS_NL5),
    (V, "peak twist {0.3603} / {0.1248} / {0.0544} rad, but the unstable range hardly changes ({814} / {825} / {806} "
        "unstable points of 1601); δ0 = 0 → 5e-6 N m s²: peak {0.1248} → {0.1379} rad, but a narrower unstable "
        "range ({825} → {473} points)", *PEAK7, *UNSTABLE_Z7, PEAK_D7[0], PEAK_D7[2], UNSTABLE_D7[0], UNSTABLE_D7[2]),
    (V, "| {2.5e-7} relative; {5.8e-7}; {0.7205} bar |", n("fig8a", "max_relative_difference_exact_constant"),
     n("fig8a", "max_relative_difference_energy_balance_exact"), n("fig8a", "minimum_p_eff_energy_balance_bar")),
    (V, "×{2.9} (loaded), ×{0.53} (idle); idle acceleration ×{5}",
     ratio("fig8c", "loaded_exact_speed_peak_to_peak", "loaded_constant_speed_peak_to_peak"),
     ratio("fig8d", "idle_exact_speed_peak_to_peak", "idle_constant_speed_peak_to_peak"),
     lambda s: s["fig8b"]["numbers"]["idle_exact_acceleration_peak_to_peak"]
     / s["fig8b"]["numbers"]["loaded_exact_acceleration_peak_to_peak"]),
    (V, "{859.3} → {422.6}, {815.5} → {774.3}, {854.0} → {721.4} rad/s at 10 bar",
     *[n("fig9", f"{p}{i}_last_mean_speed") for p in "abc" for i in (1, 3)]),
    (V, "whole branches with {8}–{10} folds each", fig9(min, "folds"), fig9(max, "folds")),
    (V, "and {717} rad/s (k0 = 0.3, to beyond 10 bar)", n("fig9", "d2_last_mean_speed")),
    (V, "but at 10 bar k0 = 0.3 runs at {716.9} rad/s against {797.4} and {794.8}; with a real crankshaft's damping",
     n("fig9", "d2_last_mean_speed"), n("fig9", "d1_last_mean_speed"), n("fig9", "d3_last_mean_speed")),
    (V, "| partly with the paper's damping: the captures move the mean speed by {10} %;",
     lambda s: 100 * (1 - s["fig9"]["numbers"]["d2_last_mean_speed"] / s["fig9"]["numbers"]["d1_last_mean_speed"])),
    (V, "max twist {9.76} / {12.81} mrad, {19} / {31} unstable points of {183} / {228}, {4} / {6} folds; with a real "
        "crankshaft's ζ1 = 0.05 (10c–d): {1.99} / {2.04} mrad, no unstable point",
     n("fig10", "a_max_twist", 1e3), n("fig10", "b_max_twist", 1e3), n("fig10", "a_unstable_points"),
     n("fig10", "b_unstable_points"), n("fig10", "a_points"), n("fig10", "b_points"), n("fig10", "a_special_points"),
     n("fig10", "b_special_points"), n("fig10", "c_max_twist", 1e3), n("fig10", "d_max_twist", 1e3)),
    (V, "the first mode's damping ({0.22} / {0.16} %)", n("fig10", "a_mode1_damping_ratio", 100),
     n("fig10", "b_mode1_damping_ratio", 100)),
    (V, "| {3e-9} relative; {6e-13} rad/s |", n("fig11", "half_13_relative_to_cylinder1"), deviation("fig11")),
    (V, "| {1.1e-4} … {5.3e-4} relative at 8 bar (at the order-4 resonance), {4.3e-6} … {4.5e-5} at 10 bar "
        "(away from resonances); +{0.24} rad/s |", cases12(min), cases12(max), cases12(min, "_10bar"),
     cases12(max, "_10bar"), n("fig12", "healthy_rigid_minus_flexible_mean_speed")),
    # Fig. 3
    (V, "**{74.081} bar at p_eff = 10 bar and {47.017} bar at 5 bar**", n("fig3", "peak_pressure_bar_peff_10"),
     n("fig3", "peak_pressure_bar_peff_5")),
    # Figs. 4, 6, 7
    (V, "| Fig. 4 (ε = 0.05): peak twist [rad] at p_eff [bar] | {0.1104} at {0.933} | {0.1234} at {3.119} | {0.0254} at "
        "{0.936} | {0.1248} at {3.173} |", *_fig4_rows("fig4")),
    (V, "| Fig. 6 (ε = 0.24): peak twist [rad] at p_eff [bar] | {0.1101} at {1.559} | {0.1587} at {23.24} | {0.0086} at "
        "{1.519} | {0.1554} at {23.05} |", *_fig4_rows("fig6")),
    (V, "Fig. 7: peak twist {0.3603} / {0.1248} / {0.0544} rad for ζ0 = 0.03 / 0.05 / 0.10 with {814} / {825} / {806} "
        "unstable points of 1601, and {0.1248} / {0.1299} / {0.1379} rad for δ0 = 0 / 2e-6 / 5e-6 N m s² with "
        "{825} / {616} / {473} unstable points.", *PEAK7, *UNSTABLE_Z7, *PEAK_D7, *UNSTABLE_D7),
    (V, "hardly changes the unstable (Sommerfeld) range, {814} / {825} / {806} points", *UNSTABLE_Z7),
    (V, "the nonlinear model peaks at {0.1191} rad at σ = {−1.94} (ω = {0.535}), against its order-1 peak of {0.1587} "
        "rad at ω ≈ 1, which is {33} % larger", n("fig6", "curve2_order2_peak_twist"), n("fig6", "curve2_order2_sigma_at_peak"),
     lambda s: 1 + 0.24 * s["fig6"]["numbers"]["curve2_order2_sigma_at_peak"], n("fig6", "curve2_peak_twist"),
     pct("fig6", "curve2_peak_twist", "curve2_order2_peak_twist")),
    (V, "multiple scales with (26) peaks at {0.4881} rad at {7.67} bar and passes the resonance, while the nonlinear "
        "model is still held at it at the end of its branch, {12} bar (σ = {−0.18}, {0.6269} rad); at ω ≈ 1/2 its "
        "order-2 twist peaks at {0.3013} rad (σ = {−2.05}) against (26)'s {0.5728} rad",
     n("fig6_fig4_shaft", "curve4_peak_twist"), n("fig6_fig4_shaft", "curve4_p_eff_at_peak_bar"),
     n("fig6_fig4_shaft", "curve2_p_eff_at_peak_bar"), n("fig6_fig4_shaft", "curve2_sigma_at_peak"),
     n("fig6_fig4_shaft", "curve2_peak_twist"), n("fig6_fig4_shaft", "curve2_order2_peak_twist"),
     n("fig6_fig4_shaft", "curve2_order2_sigma_at_peak"), n("fig6_fig4_shaft", "curve4_order2_peak_twist")),
    (V, "peaks at {0.1463} rad at σ = {−1.98}, its order-1 peak {6} % larger", n("fig6", "curve4_order2_peak_twist"),
     n("fig6", "curve4_order2_sigma_at_peak"), pct("fig6", "curve4_peak_twist", "curve4_order2_peak_twist")),
    (V, "as outside the linearization (peak twist {0.36} rad)", PEAK7[0]),
    *[(V, f"| {bar} | {{{a}}} | {{{b}}} | {{{c}}} | {{{d}}} |", *_fig8e_row(bar))
      for bar, a, b, c, d in [(1, "38.53", "0.975", "169.99", "0.525"), (2, "160.82", "0.620", "489.99", "2.572"),
                              (4, "360.29", "0.646", "1129.97", "14.394"), (6, "525.28", "1.835", "1769.95", "30.748"),
                              (8, "669.19", "2.948", "2409.93", "49.734"), (10, "798.48", "3.927", "3049.91", "70.354")]],
    (V, "exact minus constant inertia {−0.0345} rad/s at 4 bar, {+0.2024} at 10 bar", _fig8e_difference(4),
     _fig8e_difference(10)),
    (V, "the idle engine turns {3.0}–{4.4} times as fast",
     lambda s: min(s["fig8e"]["numbers"][f"idle_{b}bar_mean_speed"] / s["fig8e"]["numbers"][f"loaded_{b}bar_mean_speed"] for b in (1, 2, 4, 6, 8, 10)),
     lambda s: max(s["fig8e"]["numbers"][f"idle_{b}bar_mean_speed"] / s["fig8e"]["numbers"][f"loaded_{b}bar_mean_speed"] for b in (1, 2, 4, 6, 8, 10))),
    (V, "loaded at 2 bar ({160.82} rad/s) {0.620}, idle at 1 bar ({169.99} rad/s) {0.525}", *_fig8e_row(2)[:2], *_fig8e_row(1)[2:]),
    # Fig. 5
    (V, "that is {0.177} bar here", lambda s: 0.05 / rho_bar(s)),
    (V, "**`fig5`, p_eff = {1.4} bar, ρ̂ = {0.395}**", n("fig5", "p_eff_bar"), n("fig5", "rho_hat")),
    (V, "({471.76} s, {554.56} u, {913.56} s, {1145.19} u, {1366.37} s rad/s)",
     *[n("fig5", f"branch_crossing_{i}_mean_speed") for i in range(1, 6)]),
    (V, "| 1, below ω ≈ 1/2 | (c) multiple scales, (26) | {458.70} | {−10.83} | {0.00577} | {0.0568} |", *_fig5_table_row("ms", 1)),
    (V, "| | (r) reduced with (26) | {471.98} | {−10.56} | {0.00605} | {0.0547} |", *_fig5_table_row("reduced", 1)),
    (V, "| | (b) Eq. (14) at the speed of (26) | unbounded: twist grows {8.5} per s |", n("fig5", "eq14_growth_1")),
    (V, "| | (b) | {912.94} | {−1.74} | {0.0520} | {0.0166} |", *_fig5_table_row("eq14", 2)),
    (V, "| | (b) | {1392.17} | {+7.84} | {0.0176} | {0.0139} |", *_fig5_table_row("eq14", 3)),
    (V, "order-1 twist {5.3} % below (a), order 2 {2.7} % above; motion 3: {9.6} % and {3.3} % below", EQ14_VS_NL5[0],
     pct("fig5", "eq14_twist_order2_2", "nonlinear_twist_order2_2"), EQ14_VS_NL5[1],
     pct("fig5", "eq14_twist_order2_3", "nonlinear_twist_order2_3")),
    (V, "({0.07} % below (a) at motion 2, {1.9} % above at motion 3)", pct("fig5", "eq14_mean_speed_2", "nonlinear_mean_speed_2"),
     pct("fig5", "eq14_mean_speed_3", "nonlinear_mean_speed_3")),
    (V, "neither grows nor decays ({−0.00013} and {−0.0011} per s)", n("fig5", "eq14_growth_2"), n("fig5", "eq14_growth_3")),
    (V, "its twist growing e-fold every {0.12} s to an order-2 amplitude of {97} rad at 1 s",
     lambda s: 1 / s["fig5"]["numbers"]["eq14_growth_1"], n("fig5", "eq14_twist_order2_1")),
    (V, "(b) within {5.3} % (motion 2) and {9.6} % (motion 3) in order-1 twist", *EQ14_VS_NL5),
    (V, "| | (a) nonlinear | {471.76} | {−10.56} | {0.00553} | {0.0545} |", *_fig5_table_row("nonlinear", 1)),
    (V, "| 2, lower flank of ω ≈ 1 | (c) | {912.94} | {−1.74} | {0.0541} | {0.0178} |", *_fig5_table_row("ms", 2)),
    (V, "| | (r) | {915.22} | {−1.70} | {0.0552} | {0.0165} |", *_fig5_table_row("reduced", 2)),
    (V, "| | (a) | {913.57} | {−1.73} | {0.0549} | {0.0161} |", *_fig5_table_row("nonlinear", 2)),
    (V, "| 3, above ω ≈ 1 | (c) | {1392.17} | {+7.84} | {0.0183} | {0.0143} |", *_fig5_table_row("ms", 3)),
    (V, "| | (r) | {1405.98} | {+8.12} | {0.0179} | {0.0139} |", *_fig5_table_row("reduced", 3)),
    (V, "| | (a) | {1366.51} | {+7.33} | {0.0195} | {0.0144} |", *_fig5_table_row("nonlinear", 3)),
    (V, "with mean speeds {472}, {914} and {1367} rad/s", *NL5),
    (V, "polished {471.7624}, {913.5711}, {1366.5135} rad/s against the branch's crossings {471.7590}, {913.5575}, "
        "{1366.3678} rad/s", *NL5, *[n("fig5", f"branch_mean_speed_{k}") for k in (1, 2, 3)]),
    (V, "the mean speeds of motions 1 and 2 within {0.05} % and {0.18} %", *LIN_VS_NL5[:2]),
    (V, "the resonant twist orders within {0.4} % (order 2 of motion 1) and {0.6} % (order 1 of motion 2)",
     pct("fig5", "reduced_twist_order2_1", "nonlinear_twist_order2_1"),
     pct("fig5", "reduced_twist_order1_2", "nonlinear_twist_order1_2")),
    (V, "Motion 3 runs {2.9} % faster in (r)", LIN_VS_NL5[2]),
    (V, "the smaller twist of (r) ({8} % at order 1, {4} % at order 2", pct("fig5", "reduced_twist_order1_3", "nonlinear_twist_order1_3"),
     pct("fig5", "reduced_twist_order2_3", "nonlinear_twist_order2_3")),
    (V, "moves its speed by {39} rad/s", lambda s: s["fig5"]["numbers"]["reduced_mean_speed_3"] - s["fig5"]["numbers"]["nonlinear_mean_speed_3"]),
    (V, "for the order-1 twist, small there, (a) and (r) differ by {9} %", pct("fig5", "reduced_twist_order1_1", "nonlinear_twist_order1_1")),
    (V, "near the resonance the speeds agree to Δσ = {0.046} (r) and {0.013} (a)", dsigma5("reduced", 2),
     lambda s: abs(dsigma5("nonlinear", 2)(s))),
    (V, "by Δσ = {+0.27} (r) and {+0.26} (a)", dsigma5("reduced", 1), dsigma5("nonlinear", 1)),
    (V, "order-2 twist {0.0545} against {0.0568}) and {+0.28} (r), {−0.51} (a)", n("fig5", "nonlinear_twist_order2_1"),
     n("fig5", "ms_twist_order2_1"), dsigma5("reduced", 3), dsigma5("nonlinear", 3)),
    (V, "(ends at 60 s: {471.762}, {913.571} rad/s (a); {471.979}, {915.221} rad/s (r))",
     *[n("fig5", f"{m}_end_mean_speed_{k}") for m in ("nonlinear", "reduced") for k in (1, 2)]),
    (V, "{1392.2} → {1376.6} rad/s (a) and → {1401.0} rad/s (r) at 60 s, towards {1366.5} and {1406.0}.",
     n("fig5", "ms_mean_speed_3"), n("fig5", "nonlinear_end_mean_speed_3"), n("fig5", "reduced_end_mean_speed_3"),
     NL5[2], LIN5[2]),
    (V, "(r) within {0.05} % and {0.18} % in speed for motions 1 and 2, {2.9} % for motion 3", *LIN_VS_NL5),
    (V, "(26) needs ρ̂ ≥ {0.063} (at {776.5} rad/s) to turn", n(RHO, "no_load_trough_rho_hat"),
     n(RHO, "no_load_trough_mean_speed")),
    (V, "has {1} motion there, so the linearized models", n(RHO, "rho005_ms_motions")),
    (V, "**`fig5_rho005`: the paper's ρ̂ = 0.05** ({0.177} bar, the light-load config)", n(RHO, "rho005_p_eff_bar")),
    (V, "crosses 0.05 five times, stable and unstable in turn: {247.91} s, {254.79} u, {268.63} s, {306.56} u, "
        "{319.01} s rad/s", *[n(RHO, f"rho005_crossing_{i}_mean_speed") for i in range(1, 6)]),
    (V, "the end states are **{247.90}, {268.65} and {319.06} rad/s**", *RHO5),
    (V, "with twists up to {0.0263}, {0.0223} and {0.0191} rad (c)", *[n(RHO, f"rho005_twist_max_{k}") for k in (1, 2, 3)]),
    (V, "at {248.07}, {268.69} and {319.25} rad/s. Multiple scales (first order) has {1} motion",
     *[n(RHO, f"rho005_end_mean_speed_{k}") for k in (1, 2, 3)], n(RHO, "rho005_ms_motions")),
    (V, "comes down to a fold at **{5.551} bar** ({719.9} rad/s), the unstable middle strand runs back up to a "
        "fold at **{5.858} bar** ({658.7} rad/s)", n(SOFT, "fold_lower_p_eff_bar"), n(SOFT, "fold_lower_mean_speed"),
     n(SOFT, "fold_upper_p_eff_bar"), n(SOFT, "fold_upper_mean_speed")),
    (V, "periodic state at 5.35 bar ({610.06} rad/s, the cold start's)", n(SOFT, "start_mean_speed")),
    (V, "6.05 bar in 1400 s (**{0.0005} bar/s**)", n(SOFT, "ramp_rate_bar_per_s")),
    (V, "the ramp runs {−0.18} rad/s from the lower branch, at 5.95 bar on the way down {+2.79} rad/s",
     n(SOFT, "up_minus_branch_at_5.45bar"), n(SOFT, "down_minus_branch_at_5.95bar")),
    (V, "passes the upper fold ({5.858} bar) at 648.3 rad/s", n(SOFT, "fold_upper_p_eff_bar")),
    (V, "at t = {1167.3} s, at {5.934} bar, {0.076} bar past the fold", n(SOFT, "up_jump_time_s"),
     n(SOFT, "up_jump_p_eff_bar"), lambda s: s[SOFT]["numbers"]["up_jump_p_eff_bar"] - s[SOFT]["numbers"]["fold_upper_p_eff_bar"]),
    (V, "passes the lower fold (5.551 bar) at 740.6 rad/s", ),
    (V, "falls at t = {1182.4} s, at {5.459} bar, {0.092} bar below it", n(SOFT, "down_jump_time_s"),
     n(SOFT, "down_jump_p_eff_bar"), lambda s: s[SOFT]["numbers"]["fold_lower_p_eff_bar"] - s[SOFT]["numbers"]["down_jump_p_eff_bar"]),
    (V, "the last cycles run at {842.41} rad/s (6.05 bar, upper branch {842.20}) and "
        "{610.06} rad/s (5.35 bar, lower branch {610.05})", n(SOFT, "up_end_mean_speed"), n(SOFT, "up_end_branch_mean_speed"),
     n(SOFT, "down_end_mean_speed"), n(SOFT, "down_end_branch_mean_speed")),
    # Fig. 8
    (V, "differ by at most **{2.5e-7}** relative", n("fig8a", "max_relative_difference_exact_constant")),
    (V, "at most **{5.8e-7}** relative off", n("fig8a", "max_relative_difference_energy_balance_exact")),
    (V, "**minimum p_eff exists: {0.7205} bar**", n("fig8a", "minimum_p_eff_energy_balance_bar")),
    (V, "*stall* at **{0.7565} bar**", n("fig8a", "exact_branch_lowest_p_eff_bar")),
    (V, "loaded = the vehicle at 8 bar ({669.187} rad/s), idle = no vehicle at 1 bar ({169.994} rad/s)",
     n("fig8b", "loaded_exact_mean_speed"), n("fig8b", "idle_exact_mean_speed")),
    (V, "| loaded, exact inertia | {669.18684} | {0.2136} | {303.6} |", n("fig8c", "loaded_exact_mean_speed"),
     n("fig8c", "loaded_exact_speed_peak_to_peak"), n("fig8b", "loaded_exact_acceleration_peak_to_peak")),
    (V, "| loaded, constant inertia | {669.18685} | {0.0725} |", n("fig8c", "loaded_constant_mean_speed"),
     n("fig8c", "loaded_constant_speed_peak_to_peak")),
    (V, "| idle, exact inertia | {169.99418} | {2.921} | {1555.8} |", n("fig8d", "idle_exact_mean_speed"),
     n("fig8d", "idle_exact_speed_peak_to_peak"), n("fig8b", "idle_exact_acceleration_peak_to_peak")),
    (V, "| idle, constant inertia | {169.97860} | {5.562} |", n("fig8d", "idle_constant_mean_speed"),
     n("fig8d", "idle_constant_speed_peak_to_peak")),
    (V, "the crank accelerates **{5.1} times** as much", ratio("fig8b", "idle_exact_acceleration_peak_to_peak",
                                                             "loaded_exact_acceleration_peak_to_peak")),
    (V, "({1.5e-8} relative loaded, {9.2e-5} idle)", rel("fig8c", "loaded_constant_mean_speed", "loaded_exact_mean_speed"),
     rel("fig8d", "idle_exact_mean_speed", "idle_constant_mean_speed")),
    (V, "the exact inertia gives **{2.9} times** the", ratio("fig8c", "loaded_exact_speed_peak_to_peak", "loaded_constant_speed_peak_to_peak")),
    (V, "at least {0.214} − {0.072} = {0.14} rad/s", n("fig8c", "loaded_exact_speed_peak_to_peak"),
     n("fig8c", "loaded_constant_speed_peak_to_peak"),
     lambda s: s["fig8c"]["numbers"]["loaded_exact_speed_peak_to_peak"] - s["fig8c"]["numbers"]["loaded_constant_speed_peak_to_peak"]),
    (V, "it gives **{0.53} times**", ratio("fig8d", "idle_exact_speed_peak_to_peak", "idle_constant_speed_peak_to_peak")),
    # Fig. 9
    (V, "| 0.005 / 0.02 / 0.04 | {859.3} / {609.6} / {422.6} | {−0.124} / {−0.417} / {−0.641} |", *_fig9_row("a")),
    (V, "its elasticity is with respect to both together (the sum of the two adjoint derivatives; {−0.4172} at c = 0.02",
     n("fig9", "a2_last_elasticity")),
    (V, "| 0.008 / 0.013 / 0.02 | {815.5} / {798.5} / {774.3} | {−0.033} / {−0.056} / {−0.090} |", *_fig9_row("b")),
    (V, "| 0.25 / 0.32 / 0.45 | {854.0} / {798.5} / {721.4} | {−0.261} / {−0.283} / {−0.312} |", *_fig9_row("c")),
    *[(V, f"| {k0} | {{{zeta}}} | {{{pts}}} | {{{folds}}} | {{{unstable}}} | {{{twist}}} | {{{speed}}}",
       n("fig9", f"{p}{i}_mode1_damping_ratio", 100), n("fig9", f"{p}{i}_points"), n("fig9", f"{p}{i}_folds"),
       n("fig9", f"{p}{i}_unstable_points"), n("fig9", f"{p}{i}_max_twist", 1e3), n("fig9", f"{p}{i}_last_mean_speed"))
      for p, rows in (("d", [("0.1", "0.21", 1271, 10, 51, "186", "797.4"), ("0.3", "0.18", 1734, 10, 39, "59", "716.9"),
                             ("0.6", "0.19", 1906, 8, 34, "11", "794.8")]),
                      ("e", [("0.1", "1.87", "464", "2", "8", "24.1", "790.2"), ("0.3", "1.67", "593", "0", "0", "11.0", "796.7"),
                             ("0.6", "1.73", "620", "0", "0", "5.1", "791.8")]))
      for i, (k0, zeta, pts, folds, unstable, twist, speed) in enumerate(rows, 1)],
    (V, "a dynamic magnifier 1/(2ζ) of {236}", lambda s: 0.5 / s["fig9"]["numbers"]["d1_mode1_damping_ratio"]),
    (V, "which damps the first mode {1.87} / {1.67} / {1.73} % for k0 = 0.1 / 0.3 / 0.6 MN m/rad (a magnifier of {27}–{30})",
     *[n("fig9", f"e{i}_mode1_damping_ratio", 100) for i in (1, 2, 3)],
     lambda s: 0.5 / max(s["fig9"]["numbers"][f"e{i}_mode1_damping_ratio"] for i in (1, 2, 3)),
     lambda s: 0.5 / min(s["fig9"]["numbers"][f"e{i}_mode1_damping_ratio"] for i in (1, 2, 3))),
    (V, "order 4 at 528–534 rad/s, {8} unstable points", n("fig9", "e1_unstable_points")),
    (V, "The largest twist, {24.1} mrad at 10 bar for k0 = 0.1 MN m/rad", n("fig9", "e1_max_twist", 1e3)),
    (V, "at 10 bar the three shafts run at {790.2} / {796.7} / {791.8} rad/s, within {0.8} %",
     *[n("fig9", f"e{i}_last_mean_speed") for i in (1, 2, 3)], spread9e),
    (V, "damping leaves {2} of its {28} folds", fig9(sum, "folds", "e"), fig9(sum, "folds")),
    (V, "first mode damped {1.67}–{1.87} %): {2} folds in all, twist at most {24.1} mrad, {790.2} / {796.7} / {791.8} "
        "rad/s at 10 bar", lambda s: 100 * min(s["fig9"]["numbers"][f"e{i}_mode1_damping_ratio"] for i in (1, 2, 3)),
     n("fig9", "e1_mode1_damping_ratio", 100), fig9(sum, "folds", "e"), n("fig9", "e1_max_twist", 1e3),
     *[n("fig9", f"e{i}_last_mean_speed") for i in (1, 2, 3)]),
    (V, "yes with a real crankshaft's: within {0.8} % |", spread9e),
    (V, "its mean speed is {717} rad/s, against {797} and {795} for the other two.",
     n("fig9", "d2_last_mean_speed"), n("fig9", "d1_last_mean_speed"), n("fig9", "d3_last_mean_speed")),
    (V, "upper branches are {668.9456} / 669.0423 / 669.1419 rad/s", n("fig12", "healthy_mean_speed")),
    (V, "against {669.1868} rad/s for the rigid engine.", n("fig11", "healthy_mean_speed")),
    (V, "at 10 bar the k0 = 0.3 MN m/rad shaft runs at {716.9} rad/s against {797.4} and {794.8} rad/s for the other "
        "two, {10} % slower.", n("fig9", "d2_last_mean_speed"), n("fig9", "d1_last_mean_speed"),
     n("fig9", "d3_last_mean_speed"),
     lambda s: 100 * (1 - s["fig9"]["numbers"]["d2_last_mean_speed"] / s["fig9"]["numbers"]["d1_last_mean_speed"])),
    # Fig. 10
    (V, "--only fig10`, {1808} s for the four branches", lambda s: s["fig10"]["wall_time_s"]),
    (V, "| first mode damped [%] | {0.22} | {0.16} | {1.49} | {1.43} |",
     *[n("fig10", f"{p}_mode1_damping_ratio", 100) for p in "abcd"]),
    (V, "| max twist [mrad] | {9.76} at {6.334} bar ({534.4} rad/s) | {12.81} at {6.403} bar ({534.3} rad/s) | "
        "{1.99} at {6.150} bar | {2.04} at {6.157} bar |",
     *[f(s) for s in "ab" for f in (lambda p: n("fig10", f"{p}_max_twist", 1e3),
                                    lambda p: n("fig10", f"{p}_p_eff_at_max_twist_bar"),
                                    lambda p: n("fig10", f"{p}_mean_speed_at_max_twist"))],
     *[f(s) for s in "cd" for f in (lambda p: n("fig10", f"{p}_max_twist", 1e3),
                                    lambda p: n("fig10", f"{p}_p_eff_at_max_twist_bar"))]),
    (V, "| points, of them unstable | {183}, {19} | {228}, {31} | {90}, {0} | {93}, {0} |",
     *[n("fig10", f"{p}_{q}") for p in "abcd" for q in ("points", "unstable_points")]),
    (V, "| special points | {4} folds: {6.334} / 6.187 bar", n("fig10", "a_special_points"),
     n("fig10", "a_p_eff_at_max_twist_bar")),  # the upper fold of order 6 is the point of largest twist
    (V, "| {6} folds: the same two pairs", n("fig10", "b_special_points")),
    (V, "the unstable parts lengthen ({19} → {31} points)", n("fig10", "a_unstable_points"), n("fig10", "b_unstable_points")),
    (V, "with ζ0 = 0.01 the first mode is damped {0.22} %", n("fig10", "a_mode1_damping_ratio", 100)),
    (V, "ζ0 = 0.001 lowers it only to {0.16} %", n("fig10", "b_mode1_damping_ratio", 100)),
    (V, "9.76 → 12.81 mrad, ×{1.31}, for a damping ratio ×{0.75}", ratio("fig10", "b_max_twist", "a_max_twist"),
     ratio("fig10", "b_mode1_damping_ratio", "a_mode1_damping_ratio")),
    (V, "whose first mode is damped {1.49} and {1.43} %, do not", n("fig10", "c_mode1_damping_ratio", 100),
     n("fig10", "d_mode1_damping_ratio", 100)),
    (V, "between 0.47 and {1.43} % of first-mode damping", n("fig10", "d_mode1_damping_ratio", 100)),
    (V, "the twist at the order-6 resonance is {2.0} mrad (a shaft torque k0 × 2.0 mrad = 1.2 kN m), a fifth of (a)'s.",
     n("fig10", "c_max_twist", 1e3)),
    (V, "{1.99} → {2.04} mrad from 0.01 to 0.001, but by {2} %", n("fig10", "c_max_twist", 1e3),
     n("fig10", "d_max_twist", 1e3), pct("fig10", "d_max_twist", "c_max_twist")),
    # Fig. 11
    (V, "(healthy: {669.1868} rad/s)", n("fig11", "healthy_mean_speed")),
    (V, "| cylinder 1, 2, 3 or 4 complete | {525.277231} | {0}, {4e-16}, {−4e-16}, {−9e-16} |", n("fig11", "cylinder1_mean_speed"),
     *[n("fig11", f"cylinder{j}_relative_to_cylinder1") for j in (1, 2, 3, 4)]),
    (V, "| 50 % of cylinders 1 and 3 | {525.277232} | {2.9e-9} |", n("fig11", "half_13_mean_speed"),
     n("fig11", "half_13_relative_to_cylinder1")),
    (V, "| 25 % of all four (ours) | {525.277234} | {5.1e-9} |", n("fig11", "quarter_all_mean_speed"),
     n("fig11", "quarter_all_relative_to_cylinder1")),
    (V, "| 50 % of all four | {360.286646} | {−0.314} |", n("fig11", "half_all_mean_speed"),
     n("fig11", "half_all_relative_to_cylinder1")),
    (V, "shifted by j's firing angle to **{6e-13} rad/s**", deviation("fig11")),
    (V, "agree to **{3e-9} / {5e-9}** relative", n("fig11", "half_13_relative_to_cylinder1"),
     n("fig11", "quarter_all_relative_to_cylinder1")),
    (V, "runs at {360.29} rad/s", n("fig11", "half_all_mean_speed")),
    # Fig. 12
    (V, "mean {668.9456} rad/s, below the rigid engine's {669.1868} rad/s", n("fig12", "healthy_mean_speed"),
     n("fig11", "healthy_mean_speed")),
    (V, "the flywheel turns at {519.1739} rad/s", n("fig12", "half_13_mean_speed")),
    (V, "| cylinder 1 complete | {519.246226} | 0 |", n("fig12", "cylinder1_mean_speed")),
    (V, "| cylinder 2 complete | {519.191681} | {−1.05e-4} |", *_fig12_row("cylinder2")),
    (V, "| cylinder 3 complete | {519.097393} | {−2.87e-4} |", *_fig12_row("cylinder3")),
    (V, "| cylinder 4 complete | {518.969584} | {−5.33e-4} |", *_fig12_row("cylinder4")),
    (V, "| 50 % of 1 and 3 | {519.173872} | {−1.39e-4} |", *_fig12_row("half_13")),
    (V, "| 25 % of all four | {519.128847} | {−2.26e-4} |", *_fig12_row("quarter_all")),
    (V, "(50 % of all four: {360.1140} rad/s.)", n("fig12", "half_all_mean_speed")),
    (V, "by up to {5e-4} relative ({0.28} rad/s)", cases12(max), speed12("cylinder1", "cylinder4")),
    (V, "({0.07}–{0.30} rad/s apart)", deviation("fig12", min), deviation("fig12", max)),
    (V, "flywheel runs **{0.24} rad/s faster**", n("fig12", "healthy_rigid_minus_flexible_mean_speed")),
    (V, "(panel c, {523.3} rad/s, where the throws of the half-misfiring engine swing over {201} rad/s)",
     n("fig12", "nearest_resonance_speed_8bar"), n("fig12", "half_13_throw1_range_8bar")),
    (V, "misfire runs at {634.6} rad/s, {6} % above the first mode's crossing with order {3.5} ({598.0} rad/s)",
     n("fig12", "half_13_mean_speed_10bar"), pct("fig12", "half_13_mean_speed_10bar", "nearest_resonance_speed_10bar"),
     n("fig12", "nearest_order_10bar"), n("fig12", "nearest_resonance_speed_10bar")),
    (V, "throw 1 of the half-misfiring engine swings over {44} rad/s", n("fig12", "half_13_throw1_range_10bar")),
    *[(V, f"| {label} | {{{speed}}} | {relative} |", n("fig12", f"{case}_mean_speed_10bar"),
       *([] if case == "cylinder1" else [n("fig12", f"{case}_relative_to_cylinder1_10bar")]))
      for label, case, speed, relative in (
          ("cylinder 1 complete", "cylinder1", "634.589329", "0"),
          ("cylinder 2 complete", "cylinder2", "634.561037", "{−4.46e-5}"),
          ("cylinder 3 complete", "cylinder3", "634.562018", "{−4.30e-5}"),
          ("cylinder 4 complete", "cylinder4", "634.564485", "{−3.92e-5}"),
          ("50 % of 1 and 3", "half_13", "634.592089", "{4.3e-6}"),
          ("25 % of all four", "quarter_all", "634.592215", "{4.5e-6}"))],
    (V, "by up to {4.5e-5} relative ({0.028} rad/s), {12} times less than at the resonance",
     cases12(max, "_10bar"),
     lambda s: s["fig12"]["numbers"]["cylinder1_mean_speed_10bar"] - s["fig12"]["numbers"]["cylinder2_mean_speed_10bar"],
     lambda s: cases12(max)(s) / cases12(max, "_10bar")(s)),
    (V, "than in the rigid engine (Fig. 11: {5e-9})", n("fig11", "quarter_all_relative_to_cylinder1")),
    # docs/linear_analysis.md, section 7 (Fig. 4)
    (L, "| 1: multiple scales, (19) | {0.1104} | {−0.130} | {0.933} |", n("fig4", "curve1_peak_twist"),
     n("fig4", "curve1_sigma_at_peak"), n("fig4", "curve1_p_eff_at_peak_bar")),
    (L, "| 2: nonlinear model (collocation + continuation) | {0.1234} | {−0.111} | {3.119} (fold", n("fig4", "curve2_peak_twist"),
     n("fig4", "curve2_sigma_at_peak"), n("fig4", "curve2_p_eff_at_peak_bar")),
    (L, "| 3: constant coefficients, (19) | {0.0254} | {−0.050} | {0.936} |", n("fig4", "curve3_peak_twist"),
     n("fig4", "curve3_sigma_at_peak"), n("fig4", "curve3_p_eff_at_peak_bar")),
    (L, "| 4: multiple scales, (26) | {0.1248} | {−0.120} | {3.173} (fold", n("fig4", "curve4_peak_twist"),
     n("fig4", "curve4_sigma_at_peak"), n("fig4", "curve4_p_eff_at_peak_bar")),
    (L, "(peak {1} % high,", pct("fig4", "curve4_peak_twist", "curve2_peak_twist")),
    (L, "(19) puts the peak {11} % low", pct("fig4", "curve1_peak_twist", "curve2_peak_twist")),
    # section 8 (Fig. 6)
    (L, "| 1: multiple scales, (19) | {0.1101} | {−0.013} | {1.56} |", n("fig6", "curve1_peak_twist"),
     n("fig6", "curve1_sigma_at_peak"), n("fig6", "curve1_p_eff_at_peak_bar")),
    (L, "| 2: nonlinear model | {0.1587} | {+0.011} | {23.24} |", n("fig6", "curve2_peak_twist"),
     n("fig6", "curve2_sigma_at_peak"), n("fig6", "curve2_p_eff_at_peak_bar")),
    (L, "| 3: constant coefficients | {0.0086} | {−0.146} | {1.52} |", n("fig6", "curve3_peak_twist"),
     n("fig6", "curve3_sigma_at_peak"), n("fig6", "curve3_p_eff_at_peak_bar")),
    (L, "| 4: multiple scales, (26) | {0.1554} | {−0.025} | {23.05} |", n("fig6", "curve4_peak_twist"),
     n("fig6", "curve4_sigma_at_peak"), n("fig6", "curve4_p_eff_at_peak_bar")),
    (L, "(26) is still within {2.1} % of the nonlinear model, (19) {31} % low", pct("fig6", "curve4_peak_twist", "curve2_peak_twist"),
     pct("fig6", "curve1_peak_twist", "curve2_peak_twist")),
    # section 9 (Fig. 7)
    (L, "| ζ0 = 0.03 / 0.05 / 0.10 | {0.3603} / {0.1248} / {0.0544} | {11.51} / {3.17} / {2.03} |", *PEAK7, *PEFF7),
    (L, "| δ0 = 0 / 2e-6 / 5e-6 N m s² | {0.1248} / {0.1299} / {0.1379} | {3.17} / {3.97} / {5.19} |", *PEAK_D7, *PEFF_D7),
    (L, "at ζ0 = 0.03 the twist is {0.36} rad", PEAK7[0]),
    (L, "({825} → {473} unstable points of 1601)", UNSTABLE_D7[0], UNSTABLE_D7[2]),
    # section 10 (Fig. 5)
    (L, "{0.2824} per bar in the Fig. 4 config. The paper's ρ̂ = 0.05 is then {0.177} bar", rho_bar,
     lambda s: 0.05 / rho_bar(s)),
    (L, "(26) still needs ρ̂ = {0.063} to turn between", n(RHO, "no_load_trough_rho_hat")),
    (L, "1.4 bar (ρ̂ = {0.395}) for the comparison", n("fig5", "rho_hat")),
    *[(L, f"| {label} | {{{ms}}}, {{{ms_sigma}}} | {{{lin}}}, {{{lin_sigma}}} | {amplitude} / {{{twist}}} |",
       n("fig5", f"ms_mean_speed_{k}"), n("fig5", f"ms_sigma_{k}"), n("fig5", f"reduced_mean_speed_{k}"),
       sigma5(f"reduced_mean_speed_{k}"), n("fig5", f"reduced_twist_order1_{k}"))
      for k, (label, ms, ms_sigma, lin, lin_sigma, amplitude, twist) in enumerate(
          [("below ω ≈ 1/2", "458.70", "−10.83", "471.98", "−10.56", "0.00598", "0.00605"),
           ("lower flank of ω ≈ 1", "912.94", "−1.74", "915.22", "−1.70", "0.05538", "0.05517"),
           ("above ω ≈ 1", "1392.17", "+7.84", "1405.98", "+8.12", "0.01787", "0.01795")], 1)],
    (L, "(log growth rate {−0.00013} and {−0.0011} per s of its larger order) and the mean load speed stays at Ω "
        "({912.94} and {1392.17} rad/s)", n("fig5", "eq14_growth_2"), n("fig5", "eq14_growth_3"),
     n("fig5", "eq14_mean_speed_2"), n("fig5", "eq14_mean_speed_3")),
    (L, "its twist grows e-fold every {0.12} s ({8.5} per s) to an order-2 amplitude of {97} rad at 1 s",
     lambda s: 1 / s["fig5"]["numbers"]["eq14_growth_1"], n("fig5", "eq14_growth_1"), n("fig5", "eq14_twist_order2_1")),
    (L, "the speed to Δσ = {0.05} at the resonance and {0.27}–{0.28} at the motions away from it",
     dsigma5("reduced", 2), dsigma5("reduced", 1), dsigma5("reduced", 3)),
]


def _flat(text: str) -> str:
    return " ".join(text.split())


PAGES = {name: _flat((DOCS / name).read_text()) for name in (V, L)}


def _half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of ``printed`` (``-0.130`` -> 5e-4, ``2.5e-7`` -> 5e-9)."""
    mantissa, _, exponent = printed.partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent.replace("−", "-") or 0) - decimals)


def _value(printed: str) -> float:
    return float(printed.replace("−", "-"))


@pytest.mark.parametrize("page,phrase,values", [(p, t, v) for p, t, *v in NUMBERS],
                         ids=[f"{p}:{t[:40]}" for p, t, *_ in NUMBERS])
def test_quoted_number_is_the_result(page, phrase, values):
    printed = re.findall(r"\{(" + NUMBER + r")\}", phrase)
    assert len(printed) == len(values) == phrase.count("{"), "one value per braced number"
    text = phrase.replace("{", "").replace("}", "")
    assert text in PAGES[page], f"not in docs/{page}: {text!r}"
    for number, value in zip(printed, values):
        result = value(SUMMARY)
        assert abs(result - _value(number)) <= _half_unit(number) * (1 + 1e-9), (number, result)


def _listed_spans(page: str) -> list[tuple[int, int]]:
    spans = []
    for p, phrase, *_ in NUMBERS:
        if p == page:
            text = phrase.replace("{", "").replace("}", "")
            start = PAGES[page].find(text)
            if start >= 0:
                spans.append((start, start + len(text)))
    return spans


def _entries(summary) -> list[float]:
    values = [e["wall_time_s"] for e in summary.values()]
    return values + [v for e in summary.values() for v in e["numbers"].values()]


@pytest.mark.parametrize("page", [V, L])
def test_no_unlisted_result(page):
    """A number of >= 4 significant digits that rounds a figures.json entry is in a listed phrase."""
    spans, entries = _listed_spans(page), _entries(SUMMARY)
    unlisted = []
    for match in re.finditer(r"(?<![\w.])" + NUMBER + r"(?![\w.]*\d)", PAGES[page]):
        printed = match.group()
        digits = len(re.sub(r"\D", "", printed.partition("e")[0]).lstrip("0"))
        if digits < 4 or any(a <= match.start() < b for a, b in spans):
            continue
        if any(abs(abs(v) - abs(_value(printed))) <= _half_unit(printed) for v in entries):
            unlisted.append(printed)
    assert not unlisted, f"figures.json results quoted in docs/{page} but not in NUMBERS: {unlisted}"


def test_half_unit_reads_the_printed_digits():
    assert _half_unit("−0.130") == pytest.approx(5e-4)
    assert _half_unit("2.5e-7") == pytest.approx(5e-9)
    assert _half_unit("1414") == pytest.approx(0.5)
