"""Random malformed configs and traces give exit status 2 and one line, never a traceback
(docs/config.md, docs/identification.md, docs/reliability.md).

Each example is a bundled config (or a valid synthetic trace) with one defect drawn by
hypothesis, written to a file and run through ``enginedyn.cli.main`` in-process: ``steady`` for
a config (the whole path up to the solver; a defect that slipped through would solve, and
fail the exit-status check), ``identify`` for a trace. Derandomized: the same examples on every run.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from enginedyn.config import MAX_MAGNITUDE, MAX_YAML_NODES, load_config
from enginedyn.config_reference import config_keys
from enginedyn.io.traces import read_trace
from enginedyn.units import to_si
from tests.cli_helpers import one_line, run_main
from tests.configs import CONFIGS, raw_config

SETTINGS = settings(max_examples=20, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
BASES = ("four_cylinder_rigid.yaml", "four_cylinder_flexible.yaml", "single_cylinder_2dof.yaml")
#: quantities of a unit each, to be written where another dimension is expected
OTHER_DIMENSION = {"m": "80 mm", "kg": "8 kg", "s": "3 s", "Pa": "8 bar", "N*m": "4 N*m", "kg*m**2": "2 kg*m**2",
                   "N*m/rad": "1 MN*m/rad", "m**2": "2 m**2"}
UNITS = {k.key: k.unit.strip("`").replace("-", "dimensionless") for k in config_keys() if k.type == "quantity"}


def _leaves(data: dict, prefix: str = "") -> list[str]:
    """The dotted keys of the quantities present in a raw config."""
    out = []
    for name, value in data.items():
        key = f"{prefix}{name}"
        if isinstance(value, dict):
            out += _leaves(value, key + ".")
        elif key in UNITS:
            out.append(key)
    return out


def _set(data: dict, dotted: str, value) -> dict:
    *head, last = dotted.split(".")
    node = data
    for part in head:
        node = node[part]
    node[last] = value
    return data


def _steady(text: str | bytes) -> tuple[int, str, str]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "config.yaml")
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return run_main(["steady", str(path)])


def _refused(text: str | bytes, *expect: str) -> str:
    code, out, err = _steady(text)
    line = one_line(err, *expect)
    assert code == 2, (code, line)
    assert out == ""
    return line


@st.composite
def base_and_key(draw):
    name = draw(st.sampled_from(BASES))
    data = raw_config(name)
    return data, draw(st.sampled_from(_leaves(data)))


_not_a_number = st.one_of(
    st.booleans(), st.lists(st.floats(allow_nan=False), min_size=1, max_size=3),
    st.dictionaries(st.sampled_from(["a", "value", "unit"]), st.integers(), min_size=1, max_size=2),
    st.text(alphabet="abcxyz!?%", min_size=1, max_size=8))


@SETTINGS
@given(case=base_and_key(), value=_not_a_number)
def test_wrong_type(case, value):
    data, key = case
    _refused(yaml.safe_dump(_set(data, key, value)), key)


@SETTINGS
@given(case=base_and_key(), unit=st.sampled_from(sorted(OTHER_DIMENSION)))
def test_units_of_another_dimension(case, unit):
    data, key = case
    text = OTHER_DIMENSION[unit]
    try:
        to_si(text, UNITS[key])  # the same dimension (a radian is dimensionless: N m = N m/rad)
        text = OTHER_DIMENSION["s"]  # no key of the config is a time
    except ValueError:
        pass
    line = _refused(yaml.safe_dump(_set(data, key, text)), key)
    assert "cannot be converted" in line


@SETTINGS
@given(name=st.sampled_from(BASES), key=st.sampled_from(["engine.bore", "engine.crank_radius", "engine.rod_length",
                                                         "engine.rod_cg_from_crankpin"]),
       value=st.one_of(st.just(0.0), st.floats(-1e3, -1e-9)), text=st.booleans())
def test_negative_or_zero_length(name, key, value, text):
    if key == "engine.rod_cg_from_crankpin" and value == 0.0:
        value = -1e-3  # the rod's centre of gravity may sit on the crank pin
    shown = f"{value * 1e3:g} mm" if text else value
    _refused(yaml.safe_dump(_set(raw_config(name), key, shown)), key)


@SETTINGS
@given(case=base_and_key(), exponent=st.floats(0.5, 300.0), sign=st.sampled_from([1.0, -1.0]))
def test_huge_values(case, exponent, sign):
    """Beyond the largest magnitude of the key's unit, positive or negative: refused (a negative one
    also by the key's sign bound), never carried into the solver."""
    data, key = case
    value = sign * MAX_MAGNITUDE[UNITS[key]] * 10.0 ** exponent
    _refused(yaml.safe_dump(_set(data, key, value)), key)


def test_huge_bore_is_refused_with_its_limit():
    line = _refused(yaml.safe_dump(_set(raw_config("four_cylinder_rigid.yaml"), "engine.bore", 1e300)), "engine.bore")
    assert f"at most {MAX_MAGNITUDE['m']:g} m" in line


@SETTINGS
@given(name=st.sampled_from(BASES), data=st.data())
def test_missing_section_or_key(name, data):
    raw = raw_config(name)
    required = ["model", "engine", "load", "operating_point", "engine.bore", "engine.crank_radius", "engine.piston_mass",
                "operating_point.mean_effective_pressure"]
    if raw["model"] == "flexible":
        required += ["crankshaft", "crankshaft.output_stiffness"]
    key = data.draw(st.sampled_from(required))
    *head, last = key.split(".")
    node = raw
    for part in head:
        node = node[part]
    del node[last]
    _refused(yaml.safe_dump(raw), key)


@SETTINGS
@given(name=st.sampled_from(BASES), section=st.sampled_from(["", "engine", "load", "operating_point"]),
       key=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12), value=st.integers(0, 9))
def test_unknown_key(name, section, key, value):
    raw = raw_config(name)
    node = raw[section] if section else raw
    if key in node or (not section and key in ("crankshaft", "solver", "sensor")):
        key += "_x"
    node[key] = value
    _refused(yaml.safe_dump(raw), f"{section + '.' if section else ''}{key}: unknown key")


@SETTINGS
@given(name=st.sampled_from(BASES), position=st.floats(0.0, 1.0),
       junk=st.binary(min_size=1, max_size=4).map(lambda b: b"\xff" + b))
def test_non_utf8_bytes(name, position, junk):
    text = (CONFIGS / name).read_bytes()
    at = int(position * len(text))
    _refused(text[:at] + junk + text[at:], "cannot read")


@SETTINGS
@given(depth=st.integers(2, 40), width=st.integers(2, 12), key=st.sampled_from(["name", "engine.bore", "load.damping"]))
def test_yaml_bomb(depth, width, key):
    """Nested anchors in one value, each level ``width`` aliases of the one before: refused when
    their expansion exceeds the node limit, before it is built (bounded time and memory); one
    that stays within the limit is a wrong value of its key."""
    levels = ["&x0 [1, 2]"] + [f"&x{i} [{', '.join([f'*x{i - 1}'] * width)}]" for i in range(1, depth)]
    text = yaml.safe_dump(_set(raw_config("four_cylinder_rigid.yaml"), key, "BOMB")).replace("BOMB", f"[{', '.join(levels)}]")
    sizes = [3]
    for _ in range(1, depth):
        sizes.append(1 + width * sizes[-1])
    line = _refused(text)
    if 1 + sum(sizes) > MAX_YAML_NODES:
        assert "aliases expand" in line
    else:
        assert key in line


def test_recursive_alias():
    _refused("a: &a [1, *a]\n" + (CONFIGS / "four_cylinder_rigid.yaml").read_text(), "refers to its own anchor")


# ---------------------------------------------------------------------------------------------
# Traces for identify

ROWS = 2 * 120 + 1  # two cycles at 6 deg steps


def _trace_columns() -> dict[str, np.ndarray]:
    """A plausible trace: 6 deg steps over two cycles, a speed fluctuating about 200 rad/s, and the
    time that angle and speed give."""
    angle = 6.0 * np.arange(ROWS)
    speed = 200.0 * (1 + 0.02 * np.sin(np.radians(2 * angle)))
    time = np.concatenate([[0.0], np.cumsum(np.radians(6.0) / speed[1:])])
    return {"crank_angle_deg": angle, "speed_rad_s": speed, "time_s": time}


def _csv(columns: dict[str, np.ndarray], names: list[str] | None = None) -> str:
    names = names or list(columns)
    rows = zip(*(columns[n] for n in columns))
    return ",".join(names) + "\n" + "".join(",".join(f"{v:.12g}" for v in row) + "\n" for row in rows)


def _identify(text: str | bytes) -> tuple[int, str, str]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "trace.csv")
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return run_main(["identify", "four_cylinder_rigid.yaml", str(path)])


def test_base_trace_is_valid(tmp_path):
    path = tmp_path / "trace.csv"
    path.write_text(_csv(_trace_columns()))
    assert read_trace(path).cycles == pytest.approx(2.0)


@st.composite
def corrupted_trace(draw):
    columns = _trace_columns()
    names = list(columns)
    kind = draw(st.sampled_from(["nan", "gap", "time_back", "angle_back", "column", "cell", "short", "rpm"]))
    row = draw(st.integers(1, ROWS - 2))
    if kind == "nan":
        columns[draw(st.sampled_from(names))][row] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif kind == "gap":  # rows missing: a step of at least 5 typical ones
        width = draw(st.integers(6, 60))
        columns = {k: np.delete(v, np.arange(row, min(row + width, ROWS - 1))) for k, v in columns.items()}
    elif kind == "time_back":
        columns["time_s"][row] = columns["time_s"][row - 1] - draw(st.floats(0.0, 1e-3))
    elif kind == "angle_back":
        columns["crank_angle_deg"][row] = columns["crank_angle_deg"][row - 1] - draw(st.floats(0.0, 300.0))
    elif kind == "column":
        names[draw(st.integers(0, 1))] = draw(st.sampled_from(["angle", "speed", "rpm", "", "Speed_rad_s"]))
    elif kind == "cell":
        text = _csv(columns, names).splitlines()
        cells = text[row].split(",")
        cells[draw(st.integers(0, 2))] = draw(st.sampled_from(["", "abc", "1,2", "0x1p3q"]))
        text[row] = ",".join(cells)
        return kind, "\n".join(text) + "\n"
    elif kind == "short":
        columns = {k: v[: draw(st.integers(0, 100))] for k, v in columns.items()}
    else:
        columns["speed_rad_s"] = columns["speed_rad_s"] * 30 / math.pi
    return kind, _csv(columns, names)


@SETTINGS
@given(case=corrupted_trace())
def test_malformed_trace(case):
    kind, text = case
    code, out, err = _identify(text)
    line = one_line(err, "trace.csv")
    assert code == 2, (kind, line)
    assert out == ""


def test_non_utf8_trace():
    code, _, err = _identify(_csv(_trace_columns()).encode()[:500] + b"\xff\xfe\n")
    one_line(err, "not a readable CSV trace")
    assert code == 2


def test_bundled_config_loads():
    """The bases of the examples are valid: each defect above is what is refused."""
    for name in BASES:
        assert load_config(name).name
