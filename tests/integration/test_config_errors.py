"""Bad configs give exit status 2 and one line naming the problem; good ones resolve to SI (docs/config.md, docs/usage.md).

Every broken config is derived from a bundled config and written to ``tmp_path``. Most cases call
``enginedyn.cli.main`` in-process (fast); a few run ``python -m enginedyn validate`` in a
subprocess to check the real exit status and stderr of the console program.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml

import enginedyn
from enginedyn.cli import main
from enginedyn.config import parse_yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
RIGID = CONFIGS / "four_cylinder_rigid.yaml"
FLEXIBLE = CONFIGS / "four_cylinder_flexible.yaml"
BASES = {"rigid": RIGID, "flexible": FLEXIBLE}


# ---------------------------------------------------------------------------------------------
# Building broken configs from the bundled ones


def _raw(base: str) -> dict:
    return yaml.safe_load(BASES[base].read_text())


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False)


def _walk(data: dict, dotted: str):
    *head, last = dotted.split(".")
    for part in head:
        data = data[part]
    return data, last


def setv(dotted: str, value: Any) -> Callable[[str], str]:
    """Set one entry (by dotted key) of the parsed base config."""

    def build(base: str) -> str:
        data = _raw(base)
        node, last = _walk(data, dotted)
        node[last] = value
        return _dump(data)

    return build


def drop(*dotted: str) -> Callable[[str], str]:
    """Remove entries (by dotted key) of the parsed base config."""

    def build(base: str) -> str:
        data = _raw(base)
        for key in dotted:
            node, last = _walk(data, key)
            del node[last]
        return _dump(data)

    return build


def update(**changes: Any) -> Callable[[str], str]:
    """Several entries at once: ``update(**{"engine.firing_angles_deg": [...]})``; ``None`` removes."""

    def build(base: str) -> str:
        data = _raw(base)
        for key, value in changes.items():
            node, last = _walk(data, key)
            if value is None:
                del node[last]
            else:
                node[last] = value
        return _dump(data)

    return build


def replace(old: str, new: str) -> Callable[[str], str]:
    """Edit the base file's text (keeps comments; for typos, duplicates, YAML syntax)."""

    def build(base: str) -> str:
        text = BASES[base].read_text()
        assert old in text, f"{old!r} not in {BASES[base].name}"
        return text.replace(old, new, 1)

    return build


def append(extra: str) -> Callable[[str], str]:
    return lambda base: BASES[base].read_text() + extra


def literal(text: str) -> Callable[[str], str]:
    return lambda base: text


@dataclass
class Case:
    id: str
    build: Callable[[str], str]
    expect: list[str]  # substrings the one stderr line must contain (case-sensitive)
    base: str = "rigid"
    args: list[str] = field(default_factory=list)  # extra command-line arguments (--set)


CASES = [
    # keys
    Case("misspelled_key", replace("  bore:", "  bor:"), ["engine.bor", "unknown key", "did you mean 'bore'"]),
    Case("misspelled_vehicle_key", replace("    mass: 1275", "    mas: 1275"), ["load.vehicle.mas", "did you mean 'mass'"]),
    Case("unknown_top_level_key", append("extra_section: 1\n"), ["extra_section", "unknown key"]),
    Case("missing_required_key", drop("engine.crank_radius"), ["engine.crank_radius", "missing"]),
    Case("missing_operating_point", drop("operating_point"), ["operating_point", "missing"]),
    Case("non_string_key", append("1: 2\n"), ["key 1"]),
    Case("duplicate_key", replace("  bore: 0.080", "  bore: 0.080\n  bore: 0.081"), ["duplicate key", "bore"]),
    Case("duplicate_top_level_key", append("model: flexible\n"), ["duplicate key", "model"]),
    # geometry and thermodynamics
    Case("lambda_equal_one", setv("engine.crank_radius", 0.130), ["crank_radius", "rod_length", "< 1"]),
    Case("lambda_above_one", setv("engine.crank_radius", 0.2), ["crank_radius", "rod_length", "< 1"]),
    Case("zero_bore", setv("engine.bore", 0), ["engine.bore", "greater than 0"]),
    Case("compression_ratio_one", setv("engine.compression_ratio", 1.0), ["engine.compression_ratio", "greater than 1"]),
    Case("polytropic_index_one", setv("engine.polytropic_index", 1.0), ["engine.polytropic_index", "greater than 1"]),
    Case("rod_cg_beyond_rod", setv("engine.rod_cg_from_crankpin", 0.2), ["rod_cg_from_crankpin", "rod_length"]),
    # signs
    Case("negative_piston_mass", setv("engine.piston_mass", -0.4), ["engine.piston_mass", "-0.4"]),
    Case("negative_vehicle_mass", setv("load.vehicle.mass", -1275), ["load.vehicle.mass"]),
    Case("negative_crank_inertia", setv("engine.crank_inertia", -3.0e-3), ["engine.crank_inertia"]),
    Case("negative_flywheel_inertia", setv("load.flywheel_inertia", -0.1), ["load.flywheel_inertia"]),
    Case("negative_output_stiffness", setv("crankshaft.output_stiffness", -1.0e5), ["crankshaft.output_stiffness"], base="flexible"),
    Case("negative_throw_stiffness", setv("crankshaft.throw_stiffness", -3.0e5), ["crankshaft.throw_stiffness"], base="flexible"),
    Case("negative_damping", setv("load.damping", -0.02), ["load.damping"]),
    Case("negative_mep_with_units", setv("operating_point.mean_effective_pressure", "-8 bar"), ["operating_point.mean_effective_pressure"]),
    # misfire
    Case("misfire_above_one", setv("operating_point.misfire", [0, 0, 1.5, 0]), ["operating_point.misfire.3", "1.5"]),
    Case("misfire_negative", setv("operating_point.misfire", [-0.1, 0, 0, 0]), ["operating_point.misfire.1", "-0.1"]),
    Case("misfire_wrong_length", setv("operating_point.misfire", [0, 0, 0]), ["operating_point.misfire", "3", "4"]),
    Case("misfire_not_a_list", setv("operating_point.misfire", "none"), ["operating_point.misfire"]),
    Case("misfire_boolean", setv("operating_point.misfire", [True, 0, 0, 0]), ["operating_point.misfire.1"]),
    # firing
    Case("firing_order_repeated", setv("engine.firing_order", [1, 2, 2, 4]), ["firing_order", "[1, 2, 2, 4]", "permutation"]),
    Case("firing_order_zero_based", setv("engine.firing_order", [0, 1, 2, 3]), ["firing_order", "permutation"]),
    Case("firing_order_fraction", setv("engine.firing_order", [1, 3, 4, 2.5]), ["engine.firing_order.4"]),
    Case("firing_order_and_angles", setv("engine.firing_angles_deg", [0, 540, 180, 360]), ["firing_order", "firing_angles_deg"]),
    Case("no_firing_order_or_angles", drop("engine.firing_order"), ["firing_order", "firing_angles_deg"]),
    Case(
        "firing_angle_720",
        update(**{"engine.firing_order": None, "engine.firing_angles_deg": [0, 540, 180, 720]}),
        ["firing_angles_deg", "720"],
    ),
    # values that are not numbers
    Case("bore_not_numeric", setv("engine.bore", "abc"), ["engine.bore", "'abc'"]),
    Case("bore_wrong_units", setv("engine.bore", "80 kg"), ["engine.bore", "80 kg"]),
    Case("bore_speed_units", setv("engine.bore", "3000 rpm"), ["engine.bore", "3000 rpm"]),
    Case("bore_null", replace("  bore: 0.080", "  bore:"), ["engine.bore"]),
    Case("bore_boolean", setv("engine.bore", True), ["engine.bore"]),
    Case("bore_list", setv("engine.bore", [0.08]), ["engine.bore"]),
    Case("bore_nan", replace("  bore: 0.080", "  bore: .nan"), ["engine.bore", "finite"]),
    Case("rod_mass_inf", replace("  rod_mass: 0.50", "  rod_mass: .inf"), ["engine.rod_mass", "finite"]),
    Case("stiffness_minus_inf", replace("output_stiffness: 1.0e5", "output_stiffness: -.inf"), ["crankshaft.output_stiffness"], base="flexible"),
    Case("bore_nan_string", setv("engine.bore", "nan"), ["engine.bore", "finite"]),
    Case("mep_inf_with_units", setv("operating_point.mean_effective_pressure", "inf bar"), ["operating_point.mean_effective_pressure", "finite"]),
    Case("bore_huge_integer", replace("  bore: 0.080", "  bore: 1" + "0" * 400), ["engine.bore"]),
    # sections and choices
    Case("model_elastic", setv("model", "elastic"), ["model", "'elastic'", "rigid", "flexible"]),
    Case("inertia_variable", setv("inertia", "variable"), ["inertia", "'variable'", "exact", "constant"]),
    Case("flexible_without_crankshaft", drop("crankshaft"), ["crankshaft", "flexible"], base="flexible"),
    Case("flexible_without_throw_stiffness", drop("crankshaft.throw_stiffness"), ["crankshaft.throw_stiffness"], base="flexible"),
    Case(
        "output_damping_and_ratio",
        setv("crankshaft.output_damping", 1.0),
        ["output_damping_ratio", "output_damping"],
        base="flexible",
    ),
    Case(
        "throw_damping_reference_without_ratio",
        update(**{"crankshaft.throw_damping_ratio": None, "crankshaft.throw_damping": 0.5,
                  "crankshaft.throw_damping_ratio_reference": "output_stiffness"}),
        ["throw_damping_ratio_reference", "throw_damping_ratio"],
        base="flexible",
    ),
    Case(
        "vehicle_and_resisting_torque",
        setv("load.resisting_torque", {"constant": 1.0}),
        ["vehicle", "resisting_torque"],
    ),
    Case("section_is_a_number", setv("engine", 5), ["engine"]),
    Case("section_is_a_list", setv("load", [1, 2]), ["load"]),
    Case("solver_degree_too_high", update(solver={"degree": 20}), ["solver.degree"]),
    # not a config at all
    Case("empty_file", literal(""), ["empty"]),
    Case("only_a_comment", literal("# nothing here\n"), ["empty"]),
    Case("unclosed_flow_sequence", literal("engine: [1, 2\n"), ["not valid YAML", "line"]),
    Case("tab_garbage", literal("engine:\n\tbore: 1\n\t\t: :\n"), ["not valid YAML", "line"]),
    Case("truncated_base", lambda base: BASES[base].read_text().replace("firing_order: [1, 3, 4, 2]", "firing_order: [1, 3, 4, 2"), ["not valid YAML"]),
    Case("nul_bytes", literal("model: rigid\n\x00\x01\n"), ["not valid YAML"]),
    Case("python_object_tag", literal("!!python/object/apply:os.system ['echo hi']\n"), ["unsupported YAML", "python/object"]),
    Case(
        "python_object_tag_in_value",
        replace("  bore: 0.080", "  bore: !!python/object/apply:os.system ['echo hi']"),
        ["unsupported YAML", "python/object"],
    ),
    Case("top_level_list", lambda base: _dump([_raw(base)]), ["top level", "mapping", "list"]),
    Case("top_level_scalar", literal("just some words\n"), ["top level", "mapping"]),
    # --set
    Case("set_into_a_value", lambda base: BASES[base].read_text(), ["engine.bore.x", "engine.bore", "not a section"], args=["--set", "engine.bore.x=1"]),
    Case("set_without_equals", lambda base: BASES[base].read_text(), ["--set", "engine.bore", "KEY=VALUE"], args=["--set", "engine.bore"]),
    Case("set_empty_key", lambda base: BASES[base].read_text(), ["--set", "KEY=VALUE"], args=["--set", "=1"]),
    Case("set_empty_part", lambda base: BASES[base].read_text(), ["--set", "engine..bore"], args=["--set", "engine..bore=1"]),
    Case("set_unknown_key", lambda base: BASES[base].read_text(), ["engine.bor", "did you mean 'bore'"], args=["--set", "engine.bor=1"]),
    Case("set_bad_value", lambda base: BASES[base].read_text(), ["engine.bore", "80 kg"], args=["--set", "engine.bore=80 kg"]),
    Case("set_bad_yaml", lambda base: BASES[base].read_text(), ["--set", "engine.bore", "YAML"], args=["--set", "engine.bore=[1"]),
    Case(
        "set_list_index_out_of_range",
        lambda base: BASES[base].read_text(),
        ["operating_point.misfire.5", "1..4"],
        args=["--set", "operating_point.misfire.5=1"],
    ),
    Case(
        "set_misfire_out_of_range",
        lambda base: BASES[base].read_text(),
        ["operating_point.misfire.3"],
        args=["--set", "operating_point.misfire.3=1.5"],
    ),
]

assert len({c.id for c in CASES}) == len(CASES)

# run as a real process: the exit status and stderr of the console program itself
SUBPROCESS_CASES = {"misspelled_key", "lambda_equal_one", "empty_file", "python_object_tag", "set_into_a_value"}


def _check_one_line(code: int, err: str, expect: list[str], out: str = "") -> str:
    assert code == 2, f"exit status {code}, stderr {err!r}"
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}: {err!r}"
    line = lines[0]
    assert line.strip()
    for text in expect:
        assert text in line, f"{text!r} not in {line!r}"
    assert out == "", f"nothing expected on stdout, got {out!r}"
    return line


def _run_cli(capsys, argv: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _run_process(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "enginedyn", *argv], capture_output=True, text=True, cwd=cwd, timeout=60
    )


@pytest.mark.parametrize("case", [c for c in CASES if c.id not in SUBPROCESS_CASES], ids=lambda c: c.id)
def test_broken_config_in_process(case: Case, tmp_path, capsys):
    path = tmp_path / f"{case.id}.yaml"
    path.write_text(case.build(case.base), encoding="utf-8")
    code, out, err = _run_cli(capsys, ["validate", str(path), *case.args])
    _check_one_line(code, err, case.expect, out)


@pytest.mark.parametrize("case", [c for c in CASES if c.id in SUBPROCESS_CASES], ids=lambda c: c.id)
def test_broken_config_subprocess(case: Case, tmp_path):
    path = tmp_path / f"{case.id}.yaml"
    path.write_text(case.build(case.base), encoding="utf-8")
    proc = _run_process(["validate", str(path), *case.args], cwd=tmp_path)
    _check_one_line(proc.returncode, proc.stderr, case.expect, proc.stdout)


def test_python_tag_is_not_executed(tmp_path):
    """A YAML tag that would call os.system must be rejected, not run."""
    sentinel = tmp_path / "SENTINEL"
    path = tmp_path / "evil.yaml"
    text = RIGID.read_text().replace("  bore: 0.080", f"  bore: !!python/object/apply:os.system ['touch {sentinel}']")
    path.write_text(text)
    proc = _run_process(["validate", str(path)], cwd=tmp_path)
    _check_one_line(proc.returncode, proc.stderr, ["unsupported YAML"], proc.stdout)
    assert not sentinel.exists()


def test_missing_file(tmp_path, capsys):
    path = tmp_path / "does_not_exist.yaml"
    code, out, err = _run_cli(capsys, ["validate", str(path)])
    _check_one_line(code, err, [str(path), "no such file"], out)


def test_missing_file_subprocess(tmp_path):
    path = tmp_path / "does_not_exist.yaml"
    proc = _run_process(["validate", str(path)], cwd=tmp_path)
    _check_one_line(proc.returncode, proc.stderr, ["does_not_exist.yaml", "no such file"], proc.stdout)


def test_directory_as_path(tmp_path, capsys):
    code, out, err = _run_cli(capsys, ["validate", str(tmp_path)])
    _check_one_line(code, err, [str(tmp_path), "directory"], out)


def test_broken_config_error_from_api(tmp_path):
    """load_config raises ConfigError (a ValueError) with the same one-line message."""
    path = tmp_path / "bad.yaml"
    path.write_text(replace("  bore:", "  bor:")("rigid"))
    with pytest.raises(enginedyn.ConfigError, match=r"engine\.bor: unknown key \(did you mean 'bore'\?\)") as info:
        enginedyn.load_config(path)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_enough_cases():
    assert len(CASES) + 3 >= 25


# ---------------------------------------------------------------------------------------------
# Good input


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_bundled_configs_validate(path: Path, tmp_path, capsys):
    out_json = tmp_path / "resolved.json"
    code, out, err = _run_cli(capsys, ["validate", str(path), "--json", str(out_json)])
    assert code == 0, err
    assert err == ""
    resolved = yaml.safe_load(out)  # the printed resolved config is YAML (comment header)
    assert resolved == json.loads(out_json.read_text())
    assert resolved["model"] in ("rigid", "flexible")
    assert isinstance(resolved["engine"]["bore"], float)


def test_bundled_config_validates_subprocess(tmp_path):
    proc = _run_process(["validate", str(RIGID)], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert yaml.safe_load(proc.stdout)["engine"]["crank_radius"] == pytest.approx(0.040)


def test_exponent_without_dot_is_a_number(tmp_path):
    assert parse_yaml("a: 8e5\nb: 1E-3\nc: -2.5e+2\nd: 1e5x\n") == {"a": 800000.0, "b": 0.001, "c": -250.0, "d": "1e5x"}
    text = RIGID.read_text().replace("mean_effective_pressure: 8.0e5", "mean_effective_pressure: 8e5")
    text = text.replace("ambient_pressure: 1.0e5", "ambient_pressure: 1e5")
    assert "8e5" in text
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    config = enginedyn.load_config(path)
    assert config.operating_point.mean_effective_pressure == 800000.0
    assert config.engine.ambient_pressure == 100000.0
    assert isinstance(config.to_dict()["operating_point"]["mean_effective_pressure"], float)


def test_strings_with_units_are_converted(tmp_path, capsys):
    data = _raw("flexible")
    data["engine"]["bore"] = "80 mm"
    data["engine"]["crank_radius"] = "4 cm"
    data["operating_point"]["mean_effective_pressure"] = "8 bar"
    data["crankshaft"]["output_stiffness"] = "0.1 MN*m/rad"
    data["load"]["vehicle"]["mass"] = "1.275 t"
    path = tmp_path / "units.yaml"
    path.write_text(_dump(data))
    out_json = tmp_path / "resolved.json"
    code, out, err = _run_cli(capsys, ["validate", str(path), "--json", str(out_json)])
    assert code == 0, err
    for resolved in (json.loads(out_json.read_text()), yaml.safe_load(out)):
        assert resolved["engine"]["bore"] == pytest.approx(0.08, rel=1e-12)
        assert resolved["engine"]["crank_radius"] == pytest.approx(0.04, rel=1e-12)
        assert resolved["operating_point"]["mean_effective_pressure"] == pytest.approx(800000.0, rel=1e-12)
        assert resolved["crankshaft"]["output_stiffness"] == pytest.approx(100000.0, rel=1e-12)
        assert resolved["load"]["vehicle"]["mass"] == pytest.approx(1275.0, rel=1e-12)
    config = enginedyn.load_config(path)
    assert config.operating_point.mean_effective_pressure == pytest.approx(800000.0, rel=1e-12)
    assert config.engine.bore == pytest.approx(0.08, rel=1e-12)
    assert config.crankshaft.output_stiffness == pytest.approx(100000.0, rel=1e-12)


def test_overrides_api():
    config = enginedyn.load_config(
        RIGID, {"operating_point.mean_effective_pressure": "6 bar", "operating_point.misfire.3": 1}
    )
    assert config.operating_point.mean_effective_pressure == pytest.approx(600000.0)
    assert config.misfire == [0.0, 0.0, 1.0, 0.0]
    # the same as --set strings (values read as YAML)
    config = enginedyn.load_config(
        RIGID, ["operating_point.mean_effective_pressure=6 bar", "operating_point.misfire.3=1", "engine.bore=8.1e-2"]
    )
    assert config.operating_point.mean_effective_pressure == pytest.approx(600000.0)
    assert config.misfire == [0.0, 0.0, 1.0, 0.0]
    assert config.engine.bore == pytest.approx(0.081)
    # the base config is untouched by the overrides
    base = enginedyn.load_config(RIGID)
    assert base.operating_point.mean_effective_pressure == pytest.approx(800000.0)
    assert base.misfire == [0.0, 0.0, 0.0, 0.0]


def test_overrides_cli(tmp_path, capsys):
    out_json = tmp_path / "resolved.json"
    code, out, err = _run_cli(
        capsys,
        [
            "validate",
            str(RIGID),
            "--set",
            "operating_point.mean_effective_pressure=6 bar",
            "--set",
            "operating_point.misfire.3=1",
            "--json",
            str(out_json),
        ],
    )
    assert code == 0, err
    resolved = json.loads(out_json.read_text())
    assert resolved["operating_point"]["mean_effective_pressure"] == pytest.approx(600000.0)
    assert resolved["operating_point"]["misfire"] == [0.0, 0.0, 1.0, 0.0]
    assert yaml.safe_load(out)["operating_point"] == resolved["operating_point"]


def test_overrides_cli_subprocess_quoted_value(tmp_path):
    """The shell form --set KEY='6 bar' arrives as one argument with a space in the value."""
    out_json = tmp_path / "resolved.json"
    proc = _run_process(
        ["validate", str(RIGID), "--set", "operating_point.mean_effective_pressure='6 bar'", "--json", str(out_json)],
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    resolved = json.loads(out_json.read_text())
    assert resolved["operating_point"]["mean_effective_pressure"] == pytest.approx(600000.0)
    assert all(math.isfinite(v) for v in resolved["operating_point"]["misfire"])
