"""YAML configuration -> validated, frozen config in SI units (every key: docs/config.md).

Every number may be written plainly (SI), as ``8e5`` or as a string with units (``"8 bar"``).
Unknown keys, missing keys, wrong types, non-finite numbers and impossible values raise
:class:`~enginedyn.errors.ConfigError` with a one-line message naming the key.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal, Mapping, Sequence

import numpy as np
import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, WithJsonSchema, model_validator

from .data import bundled_config, bundled_configs
from .errors import ConfigError
from .units import to_si

# ---------------------------------------------------------------------------------------------
# YAML reading: safe loader, numbers like 8e5, duplicate keys rejected


class _Loader(yaml.SafeLoader):
    """Safe loader that reads ``8e5`` as a float and rejects duplicate keys."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise ConfigError(f"duplicate key {key!r} (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)[eE][-+]?\d+$"),
    list("-+0123456789."),
)


#: A config is a few kilobytes: larger text, or a document whose aliases expand to more nodes than
#: this (nested anchors, a "billion laughs" YAML bomb), is refused before any object is built.
MAX_YAML_CHARS = 1_000_000
MAX_YAML_NODES = 100_000


def _expanded_nodes(root: yaml.Node) -> int:
    """The number of nodes of the document with every alias expanded (each node counted once per
    path to it), computed in one pass over the distinct nodes; a cycle (recursive alias) counts as
    unbounded."""
    sizes: dict[int, float] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        children = _children(node)
        if done:
            sizes[key] = 1 + sum(sizes.get(id(c), math.inf) for c in children)
            continue
        if key in sizes:
            continue
        sizes[key] = math.inf  # on the current path: reached again before it is done, a cycle
        stack.append((node, True))
        stack.extend((c, False) for c in children if id(c) not in sizes)
    return sizes[id(root)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def parse_yaml(text: str, source: str = "<string>") -> Any:
    """Parse YAML text with the safe loader; errors become one-line ConfigErrors.

    Text longer than :data:`MAX_YAML_CHARS` characters, or with aliases that expand to more than
    :data:`MAX_YAML_NODES` nodes, is refused before it is turned into Python objects.
    """
    if len(text) > MAX_YAML_CHARS:
        raise ConfigError(f"{source}: {len(text)} characters; a config has at most {MAX_YAML_CHARS}")
    loader = None
    try:
        loader = _Loader(text)
        root = loader.get_single_node()
        if root is None:
            return None
        nodes = _expanded_nodes(root)
        if math.isinf(nodes):
            raise ConfigError("an alias refers to its own anchor (a recursive structure); only plain values are allowed")
        if nodes > MAX_YAML_NODES:
            raise ConfigError(f"its aliases expand to {nodes:.3g} values (nested anchors); a config has at most "
                              f"{MAX_YAML_NODES}")
        return loader.construct_document(root)
    except ConfigError as exc:  # duplicate key, raised by _Loader.construct_mapping
        raise ConfigError(f"{source}: {exc}") from None
    except yaml.constructor.ConstructorError as exc:
        raise ConfigError(f"{source}: unsupported YAML ({_first_line(exc.problem)}); only plain values are allowed") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{source}: not valid YAML{where}: {_first_line(problem)}") from None
    except ValueError as exc:  # e.g. an integer literal longer than Python's digit limit
        raise ConfigError(f"{source}: not valid YAML: {_first_line(exc)}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _first_line(text: object) -> str:
    return str(text).strip().splitlines()[0] if str(text).strip() else "unknown problem"


# ---------------------------------------------------------------------------------------------
# Number types with units


#: The largest magnitude of a quantity of each unit: far beyond any engine, well within floating
#: point (the model's products of lengths, masses and pressures stay finite).
MAX_MAGNITUDE = {"m": 100.0, "m**2": 1e4, "kg": 1e7, "kg*m**2": 1e7, "kg/m**3": 1e5, "m/s**2": 1e4, "Pa": 1e9,
                 "N*m": 1e9, "N*m/rad": 1e12, "N*m*s/rad": 1e9, "N*m*s**2/rad**2": 1e9, "dimensionless": 1e6}
MAX_CYLINDERS = 32


def _bounded_si(value: object, unit: str) -> float:
    """``value`` in ``unit`` (see :func:`~enginedyn.units.to_si`), at most :data:`MAX_MAGNITUDE` in magnitude."""
    number = to_si(value, unit)
    limit = MAX_MAGNITUDE[unit]
    if abs(number) > limit:
        shown = "" if unit == "dimensionless" else f" {unit}"
        raise ValueError(f"{number:.4g}{shown} is beyond any engine (magnitude at most {limit:g}{shown})")
    return number


def _quantity(unit: str, description: str, **bounds: float):
    """An SI float field that also accepts strings with units."""
    return Annotated[
        float,
        BeforeValidator(lambda v: _bounded_si(v, unit)),
        Field(description=f"{description} [{unit}]", **bounds),
        WithJsonSchema(
            {
                "anyOf": [{"type": "number"}, {"type": "string", "description": f"quantity convertible to {unit}"}],
                "description": f"{description} [{unit}]",
            }
        ),
    ]


Length = lambda d: _quantity("m", d, gt=0)  # noqa: E731
Mass = lambda d: _quantity("kg", d, ge=0)  # noqa: E731
Inertia = lambda d: _quantity("kg*m**2", d, ge=0)  # noqa: E731
Damping = lambda d: _quantity("N*m*s/rad", d, ge=0)  # noqa: E731
Stiffness = lambda d: _quantity("N*m/rad", d, gt=0)  # noqa: E731
Ratio = lambda d, **b: _quantity("dimensionless", d, **b)  # noqa: E731


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Engine(_Section):
    """Engine geometry, masses and thermodynamics (docs/model.md sections 1-3); N cylinders, one throw each."""

    firing_order: list[int] | None = Field(
        None, description="cylinder numbers in firing sequence, a permutation of 1..N, fired at even intervals "
        "of 720/N deg; excludes engine.firing_angles_deg (give exactly one)"
    )
    firing_angles_deg: list[Annotated[float, BeforeValidator(lambda v: to_si(v, "degree"))]] | None = Field(
        None, description="firing angle phi_j of each cylinder, in cylinder order 1..N: the crank angle of cylinder 1's "
        "frame at cylinder j's firing TDC, in [0, 720); excludes engine.firing_order [deg]"
    )
    bore: Length("cylinder bore B")
    crank_radius: Length("crank radius r (half the stroke), less than engine.rod_length")
    rod_length: Length("connecting-rod length l")
    compression_ratio: Ratio("compression ratio r_c, > 1", gt=1)
    polytropic_index: Ratio("polytropic index k of compression and expansion, > 1", gt=1) = 1.3
    ambient_pressure: _quantity("Pa", "ambient pressure p_a, the pressure of the exhaust and intake strokes", gt=0) = 1.0e5
    piston_mass: Mass("piston mass m_p")
    rod_mass: Mass("connecting-rod mass m_r")
    rod_cg_from_crankpin: _quantity(
        "m", "distance l_G of the rod's centre of gravity from the crank pin, at most engine.rod_length", ge=0
    )
    rod_inertia_cg: Inertia("moment of inertia I_G of the rod about its centre of gravity")
    crank_inertia: Inertia("moment of inertia I_c of one throw of the crankshaft")
    valvetrain_inertia: Inertia("valve-train inertia I_V, carried by throw 1") = 0.0
    cylinder_damping: Damping("absolute viscous damping c_d of each throw") = 0.0

    @model_validator(mode="after")
    def _check(self) -> "Engine":
        if (self.firing_order is None) == (self.firing_angles_deg is None):
            raise ValueError("give exactly one of firing_order or firing_angles_deg")
        n = self.cylinders
        if n > MAX_CYLINDERS:
            key = "firing_order" if self.firing_order is not None else "firing_angles_deg"
            raise ValueError(f"{key}: {n} cylinders; an engine has at most {MAX_CYLINDERS}")
        if self.firing_order is not None:
            if n == 0 or sorted(self.firing_order) != list(range(1, n + 1)):
                raise ValueError(f"firing_order: {self.firing_order} is not a permutation of 1..{n}")
        else:
            if len(self.firing_angles_deg) == 0:
                raise ValueError("firing_angles_deg: needs one angle per cylinder")
            bad = [a for a in self.firing_angles_deg if not 0.0 <= a < 720.0]
            if bad:
                raise ValueError(f"firing_angles_deg: {bad} outside [0, 720)")
        if self.crank_radius >= self.rod_length:
            raise ValueError(
                f"crank_radius/rod_length = {self.crank_radius / self.rod_length:.4g}: lambda = r/l must be < 1"
            )
        if self.rod_cg_from_crankpin > self.rod_length:
            raise ValueError(
                f"rod_cg_from_crankpin = {self.rod_cg_from_crankpin:g} m exceeds rod_length = {self.rod_length:g} m"
            )
        return self

    @property
    def cylinders(self) -> int:
        """Number of cylinders N."""
        return len(self.firing_order if self.firing_order is not None else self.firing_angles_deg)


class Crankshaft(_Section):
    """Torsional flexibility of the crankshaft (docs/model.md section 5): required by model flexible, unused by rigid."""

    throw_stiffness: Stiffness(
        "torsional stiffness k1 between neighbouring throws; required when N > 1"
    ) | None = None
    throw_damping_ratio: Ratio(
        "damping ratio zeta1 of k1, c1 = 2 zeta1 sqrt(k I0) with the mean throw inertia I0 and k as "
        "crankshaft.throw_damping_ratio_reference says; excludes crankshaft.throw_damping (neither given: c1 = 0)", ge=0
    ) | None = None
    throw_damping_ratio_reference: Literal["throw_stiffness", "output_stiffness"] = Field(
        "throw_stiffness", description="the stiffness k of c1 = 2 zeta1 sqrt(k I0): throw_stiffness (k1, the damping "
        "ratio of the section) or output_stiffness (k0, as the paper's Sec. 4 refers every damping ratio to "
        "sqrt(k0 I0)); only with crankshaft.throw_damping_ratio (docs/model.md section 7)")
    throw_damping: Damping("absolute damping c1 between neighbouring throws; excludes crankshaft.throw_damping_ratio") | None = None
    output_stiffness: Stiffness("torsional stiffness k0 between throw N and the load")
    output_damping_ratio: Ratio(
        "damping ratio zeta0 of k0, c0 = 2 zeta0 sqrt(k0 I0) with the mean throw inertia I0; excludes "
        "crankshaft.output_damping (neither given: c0 = 0)", ge=0
    ) | None = None
    output_damping: Damping("absolute damping c0 between throw N and the load; excludes crankshaft.output_damping_ratio") | None = None

    @model_validator(mode="after")
    def _check(self) -> "Crankshaft":
        for name in ("throw", "output"):
            if getattr(self, f"{name}_damping_ratio") is not None and getattr(self, f"{name}_damping") is not None:
                raise ValueError(f"give {name}_damping_ratio or {name}_damping, not both")
        if self.throw_damping_ratio_reference != "throw_stiffness" and self.throw_damping_ratio is None:
            raise ValueError("throw_damping_ratio_reference applies to throw_damping_ratio, which is not given")
        return self


class Vehicle(_Section):
    """Road vehicle in gear, reduced to the crankshaft (Eqs. 10-13); excludes load.resisting_torque."""

    mass: _quantity("kg", "vehicle mass m", gt=0)
    wheel_radius: Length("wheel radius r_w")
    gear_ratio: Ratio("transmission ratio n_t: engine turns per driveshaft turn", gt=0)
    final_drive: Ratio("final-drive ratio n_f: driveshaft turns per wheel turn", gt=0)
    rolling_resistance: Ratio("rolling-resistance coefficient mu_r", ge=0)
    grade: Ratio("road grade, rise over run (added to mu_r)") = 0.0
    drag_coefficient: Ratio("aerodynamic drag coefficient c_D", ge=0)
    frontal_area: _quantity("m**2", "frontal area A_f", ge=0)
    air_density: _quantity("kg/m**3", "air density rho", ge=0) = 1.2
    gravity: _quantity("m/s**2", "gravitational acceleration g", gt=0) = 9.81
    driveline_damping: Damping("equivalent viscous damping c_m of the driveline at the crankshaft (gamma0 = c_m)") = 0.0
    transmission_inertia: Inertia("transmission inertia I_t, at engine speed") = 0.0
    driveshaft_inertia: Inertia("driveshaft inertia I_d, at driveshaft speed") = 0.0
    wheel_inertia: Inertia("inertia I_w of all wheels with their axle shafts, at wheel speed") = 0.0


class ResistingTorque(_Section):
    """Resisting torque M_R(w) = constant + linear w + quadratic w|w| at load speed w (Eq. 9); excludes load.vehicle."""

    constant: _quantity("N*m", "constant term beta0 of M_R") = 0.0
    linear: _quantity("N*m*s/rad", "linear coefficient gamma0 of M_R", ge=0) = 0.0
    quadratic: _quantity("N*m*s**2/rad**2", "quadratic coefficient delta0 of M_R", ge=0) = 0.0
    inertia: Inertia("load inertia, added to load.flywheel_inertia in I_L") = 0.0


class Load(_Section):
    """Flywheel and load (docs/model.md section 4): a vehicle, an explicit resisting torque, or neither (M_R = 0)."""

    flywheel_inertia: Inertia("flywheel inertia, part of the load inertia I_L (Eq. 13)") = 0.0
    damping: Damping("absolute viscous damping at the load: c (rigid model) or c_L (flexible model)") = 0.0
    vehicle: Vehicle | None = None
    resisting_torque: ResistingTorque | None = None

    @model_validator(mode="after")
    def _check(self) -> "Load":
        if self.vehicle is not None and self.resisting_torque is not None:
            raise ValueError("give vehicle or resisting_torque, not both")
        return self


class OperatingPoint(_Section):
    """Mean effective pressure and per-cylinder misfire levels (docs/model.md section 2)."""

    mean_effective_pressure: _quantity("Pa", "mean effective pressure p_eff: a healthy cylinder's net work per cycle "
                                       "is p_eff V_d", ge=0)
    misfire: list[Ratio("misfire level m_j of each cylinder, in cylinder order 1..N: cylinder j runs with "
                        "p_eff (1 - m_j); 0 healthy, 1 complete misfire; unset: all 0", ge=0, le=1)] | None = None


class Solver(_Section):
    """Collocation mesh and IPOPT settings of every periodic solution (docs/steady_state.md); unset: the defaults."""

    intervals: int | None = Field(None, ge=1, le=4096, description="collocation intervals per 720 deg cycle; unset: 64")
    degree: int | None = Field(None, ge=1, le=9, description="collocation degree d; unset: 4")
    tolerance: float | None = Field(None, gt=0, description="IPOPT tolerance of the collocation system; unset: 1e-13")
    max_iterations: int | None = Field(None, ge=1, le=100_000, description="IPOPT iteration limit, and of the condensed "
                                          "Newton steps before IPOPT (at most 12 of them); unset: 200")
    error_tolerance: float | None = Field(
        None, gt=0, lt=1, description="largest relative discretization error of a steady state or branch point (its "
        "difference to the orbit on twice the intervals): the interval count is halved or doubled until the estimate "
        "holds (along a branch: at its first, every 10th, last and special points); unset: no control")
    fallback_time_limit: float | None = Field(
        None, gt=0, le=86_400, description="seconds the fallback of a failed cold start (routes, then a march; "
        "docs/reliability.md) may take, checked between its solves; unset: 60")


class Sensor(_Section):
    """The crank-wheel sensor of measured traces (docs/decode.md), read by decode, trace and identify; their flags override it."""

    wheel: str = Field("60-2", description="crank wheel: POSITIONS-MISSING[-MISSING...] such as 60-2, 36-1, 36-2-1, "
                       "a list of tooth angles '0,6,12,...' [deg], or auto (decode: found from the recording)")
    tdc_offset_deg: Annotated[float, BeforeValidator(lambda v: to_si(v, "degree"))] = Field(
        0.0, description="crank angle of cylinder 1's firing TDC after the first edge following the wheel's gap [deg]")
    tooth_error_deg: Annotated[float, BeforeValidator(lambda v: to_si(v, "degree"))] = Field(
        0.05, ge=0, description="standard deviation of the wheel's edge positions, 0 for an ideal encoder [deg]")
    location: Literal["crank", "flywheel"] = Field(
        "flywheel", description="where the wheel sits: flywheel (the load coordinate) or crank (throw 1 of a flexible "
        "crankshaft: trace records and identify fits its angle theta_1 = psi + z_1; the same for a rigid one)")

    @model_validator(mode="after")
    def _check(self) -> "Sensor":
        from .sensors.wheel import CrankWheel

        if self.wheel.strip().lower() != "auto":
            CrankWheel.parse(self.wheel)
        return self


class Config(_Section):
    """A complete enginedyn study; every number in SI units, or a string with units."""

    name: str = Field("", description="title of the study, carried into results and plots")
    model: Literal["rigid", "flexible"] = Field(
        description="rigid: one angle for the whole crankshaft (Eqs. 3, 6); flexible: one angle per throw and one "
        "for the load, joined by torsional springs (Eqs. 4, 5, 7; needs crankshaft)"
    )
    inertia: Literal["exact", "constant"] = Field(
        "exact", description="exact: the slider-crank inertia I_E(alpha); constant: its mean I0 (docs/model.md section 5)"
    )
    engine: Engine
    crankshaft: Crankshaft | None = None
    load: Load
    operating_point: OperatingPoint
    solver: Solver = Solver()
    sensor: Sensor | None = None

    @model_validator(mode="after")
    def _check(self) -> "Config":
        n = self.engine.cylinders
        misfire = self.operating_point.misfire
        if misfire is not None and len(misfire) != n:
            raise ValueError(f"operating_point.misfire: {len(misfire)} levels given for {n} cylinders")
        if self.model == "flexible":
            if self.crankshaft is None:
                raise ValueError("crankshaft: section required for model 'flexible'")
            if n > 1 and self.crankshaft.throw_stiffness is None:
                raise ValueError("crankshaft.throw_stiffness: required for a flexible engine with more than one cylinder")
        _check_inertia_positive(self.engine)
        return self

    @property
    def cylinders(self) -> int:
        return self.engine.cylinders

    @property
    def misfire(self) -> list[float]:
        """Misfire level per cylinder (zeros when not given)."""
        m = self.operating_point.misfire
        return list(m) if m is not None else [0.0] * self.cylinders

    @property
    def firing_angles(self) -> np.ndarray:
        """Firing angles phi_j in rad, cylinder order 1..N (docs/model.md section 3)."""
        from .physics.layout import firing_angles

        return firing_angles(self.engine.firing_order, self.engine.firing_angles_deg)

    def to_dict(self) -> dict:
        """Resolved config in SI, as plain Python values."""
        return self.model_dump(mode="json", exclude_none=True)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Config":
        """A new validated config with dotted-key overrides applied (see :func:`apply_overrides`)."""
        raw = self.model_dump(mode="python", exclude_none=True)
        return validate(apply_overrides(raw, overrides))


def _check_inertia_positive(engine: Engine) -> None:
    """Reject rod data for which I_E(alpha) <= 0 somewhere (I2 may be negative)."""
    from .physics.kinematics import sampled_inertia

    i_e = sampled_inertia(engine, np.linspace(0.0, math.pi, 721))
    if i_e.min() <= 0.0:
        raise ValueError(
            f"engine: equivalent inertia I_E reaches {i_e.min():.3g} kg m^2 <= 0 "
            "(rod_inertia_cg too small for rod_mass and rod_cg_from_crankpin)"
        )


# ---------------------------------------------------------------------------------------------
# Overrides, loading, validation


def apply_overrides(raw: Any, overrides: Mapping[str, Any]) -> dict:
    """Return a copy of the raw config mapping with dotted-key overrides applied.

    ``{"operating_point.mean_effective_pressure": "6 bar"}`` sets one entry; list elements are
    addressed by their 1-based position (``operating_point.misfire.3``, cylinder 3); a value of
    ``None`` removes the entry.
    """
    data = copy.deepcopy(raw) if raw is not None else {}
    if not isinstance(data, dict):
        raise ConfigError("config: the top level must be a mapping of keys to values")
    for key, value in overrides.items():
        parts = key.split(".")
        if not key or any(p == "" for p in parts):
            raise ConfigError(f"override {key!r}: not a dotted key")
        node: Any = data
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or not 1 <= int(part) <= len(node):
                    raise ConfigError(f"override {key}: {where!r} is not an element 1..{len(node)} of the list")
                index = int(part) - 1
                if last:
                    if value is None:
                        raise ConfigError(f"override {key}: cannot remove a list element")
                    node[index] = value
                else:
                    node = node[index]
            elif isinstance(node, dict):
                if last:
                    if value is None:
                        node.pop(part, None)
                    else:
                        node[part] = value
                else:
                    if node.get(part) is None:
                        node[part] = {}
                    node = node[part]
            else:
                raise ConfigError(f"override {key}: {'.'.join(parts[:depth])!r} is a value, not a section")
    return data


def parse_set_arguments(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=3", "c=8 bar"]`` -> ``{"a.b": 3, "c": "8 bar"}`` (values read as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r}: expected KEY=VALUE")
        out[key.strip()] = parse_yaml(text, source=f"override {key.strip()}") if text.strip() else ""
    return out


def validate(raw: Any) -> Config:
    """Validate a raw mapping (e.g. from YAML) into a :class:`Config`."""
    if raw is None:
        raise ConfigError("config is empty")
    if not isinstance(raw, dict):
        raise ConfigError(f"config: the top level must be a mapping of keys to values, got {type(raw).__name__}")
    try:
        return Config.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc)) from None


def load_config(source: str | Path | Mapping, overrides: Mapping[str, Any] | Sequence[str] | None = None) -> Config:
    """Load and validate a config from a YAML file, YAML text or a mapping.

    Parameters
    ----------
    source
        Path to a YAML file, the file name of a bundled config (``"four_cylinder_rigid.yaml"``,
        used when no such file exists; see :func:`enginedyn.data.bundled_configs`), or an
        already parsed mapping.
    overrides
        Dotted-key overrides, as a mapping or as ``"KEY=VALUE"`` strings (``--set``).
    """
    if isinstance(source, Mapping):
        raw = copy.deepcopy(dict(source))
        origin = "config"
    else:
        path = Path(source)
        if len(path.parts) == 1 and not path.exists() and path.name in bundled_configs():
            path = bundled_config(path.name)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{path}: no such file") from None
        except IsADirectoryError:
            raise ConfigError(f"{path}: is a directory, expected a YAML file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read ({exc.__class__.__name__})") from None
        origin = str(path)
        raw = parse_yaml(text, source=origin)
        if raw is None:
            raise ConfigError(f"{origin}: config is empty")
    if overrides:
        if not isinstance(overrides, Mapping):
            overrides = parse_set_arguments(list(overrides))
        raw = apply_overrides(raw, overrides)
    try:
        return validate(raw)
    except ConfigError as exc:
        raise ConfigError(f"{origin}: {exc}") from None


def json_schema() -> dict:
    """JSON Schema of the config file."""
    return Config.model_json_schema()


_MESSAGE_CLEANUP = [
    (re.compile(r"^Value error, "), ""),
    (re.compile(r"^Assertion failed, "), ""),
]


def _format_validation_error(exc: ValidationError) -> str:
    errors = exc.errors(include_url=False)
    # a misspelled key gives both "missing" (the right name) and "extra_forbidden" (the typo):
    # report the typo, with its suggestion
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    loc = ".".join(str(p + 1) if isinstance(p, int) else str(p) for p in err["loc"])
    msg = err["msg"]
    for pattern, repl in _MESSAGE_CLEANUP:
        msg = pattern.sub(repl, msg)
    kind = err["type"]
    if kind == "extra_forbidden":
        return f"{loc}: unknown key{_suggest(err['loc'])}"
    if kind == "missing":
        return f"{loc}: missing required key"
    if kind == "invalid_key":
        parent = ".".join(str(p + 1) if isinstance(p, int) else str(p) for p in err["loc"][:-1])
        return f"{parent + ': ' if parent else ''}key {err['input']!r} is not a name (keys must be strings)"
    if "input" in err and kind not in ("value_error",) and not isinstance(err["input"], dict):
        msg = f"{msg}, got {err['input']!r}"
    if err["loc"] and kind == "value_error" and msg.split(":")[0] in _FIELD_NAMES:
        # the message of a section validator already names its key
        prefix = ".".join(str(p) for p in err["loc"])
        return f"{prefix + '.' if prefix else ''}{msg}"
    return f"{loc}: {msg}" if loc else msg


_FIELD_NAMES = {
    name
    for section in (Engine, Crankshaft, Vehicle, ResistingTorque, Load, OperatingPoint, Solver, Sensor, Config)
    for name in section.model_fields
} | {"engine"}


def _suggest(loc: tuple) -> str:
    """' (did you mean 'bore'?)' for a misspelled key."""
    import difflib

    section: type[BaseModel] = Config
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = section.model_fields.get(part)
        if field is None:
            return ""
        ann = field.annotation
        candidates = [a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel)]
        if not candidates:
            return ""
        section = candidates[0]
    close = difflib.get_close_matches(str(loc[-1]), list(section.model_fields), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
