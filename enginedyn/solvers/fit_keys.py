"""Config parameters estimated by a fit (``identify --fit KEY``, docs/identification.md).

A fitted key is an entry of the model's parameter vector (``EngineModel.parameter_names``): its
index, its start value and the admissible range that the config schema gives it (an inertia
``>= 0``, a stiffness ``> 0``, a misfire level in ``[0, 1]``), which the fit keeps as bounds.
The fit works in the scaled unknown ``value / scale``. :func:`constant_load_entry` maps the
constant load torque beta0 onto the entry that carries it.

``sensor.tdc_offset_deg`` (:data:`TDC_OFFSET_KEY`) is no parameter of the dynamics but of the
measurement: the trace numbers the wheel's edges with the config's offset ``T0`` (0 without a
sensor section), and with cylinder 1's firing TDC really ``T`` deg after the wheel's reference
edge the model's crank angle of a row at trace angle ``theta`` is ``theta + T0 - T``. Fitted, it
is kept within :data:`TDC_WINDOW` of its start, the window of edge passages the fits cover.
"""

from __future__ import annotations

import math
import types
import typing
from dataclasses import dataclass
from typing import Mapping, Sequence

import annotated_types
import numpy as np
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from ..config import Config
from ..errors import ConfigError, InputError
from ..models import EngineModel
from ..models.parameters import parameter_table
from ..units import to_si

TDC_OFFSET_KEY = "sensor.tdc_offset_deg"
TDC_WINDOW = 0.2  # [rad] the largest change of the TDC offset from its start that a fit covers


@dataclass(frozen=True)
class FitKey:
    """One fitted parameter: dotted ``key``, ``index`` in p (-1: none, the TDC offset), ``start``
    value [SI, the offset in deg] and bounds [SI]."""

    key: str
    index: int
    start: float
    lower: float
    upper: float

    @property
    def scale(self) -> float:
        """The unit of the scaled unknown: the start's magnitude (1 for a start at 0)."""
        return abs(self.start) if self.start != 0 else 1.0

    def undetermined_above(self, value: float) -> float:
        """The 95 % half-width beyond which the data do not determine the key: the magnitude of
        ``value`` (or of the start, if larger); for the TDC offset, an angle whose zero means
        nothing, the window the fit covers [deg]."""
        if self.key == TDC_OFFSET_KEY:
            return math.degrees(TDC_WINDOW)
        return max(abs(value), abs(self.start), 1e-300)


def schema_bounds(key: str) -> tuple[float, float]:
    """``(lower, upper)`` of a numeric config key from the config schema (``-inf``/``inf`` where it has none).

    List elements (``operating_point.misfire.3``) take the bounds of the list's items.
    """
    annotation: typing.Any = Config
    constraints: list = []
    for part in key.split("."):
        cls = _model_class(annotation)
        if cls is not None and part in cls.model_fields:
            info = cls.model_fields[part]
            annotation, constraints = info.annotation, list(info.metadata)
        elif _list_item(annotation) is not None and part.isdigit():
            annotation, constraints = _list_item(annotation), []
        else:
            raise InputError(f"fit: {key}: not a key of the config")
    constraints += _annotated_constraints(annotation)
    lower, upper = -math.inf, math.inf
    for c in constraints:
        if isinstance(c, (annotated_types.Gt, annotated_types.Ge)):
            lower = max(lower, float(getattr(c, "gt", getattr(c, "ge", None))))
        elif isinstance(c, (annotated_types.Lt, annotated_types.Le)):
            upper = min(upper, float(getattr(c, "lt", getattr(c, "le", None))))
    return lower, upper


def _unwrap(annotation) -> list:
    """The alternatives of an annotation: ``X | None`` -> [X], anything else -> [itself]."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return [a for a in typing.get_args(annotation) if a is not type(None)]
    return [annotation]


def _model_class(annotation):
    for a in _unwrap(annotation):
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
    return None


def _list_item(annotation):
    for a in _unwrap(annotation):
        if typing.get_origin(a) is list:
            return typing.get_args(a)[0]
    return None


def _annotated_constraints(annotation) -> list:
    """The bound constraints inside ``Annotated[float, ..., Field(gt=...)]`` (also within ``| None``)."""
    found = []
    for a in _unwrap(annotation):
        if typing.get_origin(a) is typing.Annotated:
            for meta in typing.get_args(a)[1:]:
                found.extend(meta.metadata if isinstance(meta, FieldInfo) else [meta])
    return found


def fit_keys(model: EngineModel, specs: Sequence[str], p: np.ndarray | None = None, *,
             reserved: Mapping[str, str] | None = None) -> list[FitKey]:
    """The fitted parameters of ``specs``: each ``KEY`` (start at its value in ``p``, default the
    model's) or ``KEY=VALUE`` (start at VALUE, a number or a quantity with units).

    Raises
    ------
    InputError
        Naming the key: not a numeric parameter of the model, given twice, ``reserved`` (key ->
        why it cannot be fitted), or a start value outside the schema's bounds.
    """
    p = model.p0 if p is None else np.asarray(p, dtype=float)
    reserved = reserved or {}
    names = model.parameter_names
    out: list[FitKey] = []
    for spec in specs:
        key, sep, text = str(spec).partition("=")
        key = key.strip()
        if any(f.key == key for f in out):
            raise InputError(f"fit: {key}: given twice")
        if key == TDC_OFFSET_KEY:
            out.append(_tdc_offset_key(model, p, text.strip() if sep else None))
            continue
        if key not in names:
            raise InputError(f"fit: {key}: not a numeric parameter of this config; one of: {', '.join(names)}")
        if key in reserved:
            raise InputError(f"fit: {key}: {reserved[key]}")
        lower, upper = schema_bounds(key)
        start = float(p[model.parameter_index(key)])
        if sep:
            try:
                start = parameter_table(model.config.with_overrides({key: text.strip()}))[key]
            except ConfigError as exc:
                raise InputError(f"fit: {key}={text.strip()}: {exc}") from None
        if not lower <= start <= upper:
            raise InputError(f"fit: {key}: the start {start:g} lies outside the admissible range [{lower:g}, {upper:g}]")
        out.append(FitKey(key=key, index=model.parameter_index(key), start=start, lower=lower, upper=upper))
    return out


def nominal_tdc_offset(model: EngineModel, p: np.ndarray) -> float:
    """The TDC offset [deg] the trace's angles are numbered with: the config's (``p``), 0 without a sensor section."""
    names = model.parameter_names
    return float(p[names.index(TDC_OFFSET_KEY)]) if TDC_OFFSET_KEY in names else 0.0


def tdc_start_shift(model: EngineModel, p: np.ndarray, keys: Sequence[FitKey]) -> float:
    """``T0 - T_start`` [deg]: what to add to a trace's angles to make them the model's at the
    start of a fitted TDC offset (0 when it is not fitted)."""
    start = [f.start for f in keys if f.key == TDC_OFFSET_KEY]
    return nominal_tdc_offset(model, p) - start[0] if start else 0.0


def _tdc_offset_key(model: EngineModel, p: np.ndarray, text: str | None) -> FitKey:
    """The TDC offset as a fitted key: start at ``text`` (deg or a quantity) or the nominal offset."""
    start = nominal_tdc_offset(model, p)
    if text is not None:
        try:
            start = to_si(text, "degree")
        except ValueError as exc:
            raise InputError(f"fit: {TDC_OFFSET_KEY}={text}: {exc}") from None
    window = math.degrees(TDC_WINDOW)
    return FitKey(key=TDC_OFFSET_KEY, index=-1, start=start, lower=start - window, upper=start + window)


def constant_load_entry(model: EngineModel, p: np.ndarray) -> tuple[str, float, float]:
    """The parameter entry that carries the constant load torque beta0 [N m]: ``(key, offset,
    per_beta0)`` with ``p[key] = offset + per_beta0 * beta0``: ``load.resisting_torque.constant``
    itself, or for a vehicle the grade (beta0 = (r_w / n) m g (mu_r + grade) is linear in it).

    Raises
    ------
    InputError
        When the config has neither (no constant load torque).
    """
    names = model.parameter_names
    if "load.resisting_torque.constant" in names:
        return "load.resisting_torque.constant", 0.0, 1.0
    if "load.vehicle.grade" in names:
        i = model.parameter_index("load.vehicle.grade")
        beta0 = model.derived(p)["load_constant"]
        bumped = np.asarray(p, dtype=float).copy()
        bumped[i] += 1.0
        per_grade = model.derived(bumped)["load_constant"] - beta0
        return "load.vehicle.grade", float(p[i] - beta0 / per_grade), 1.0 / per_grade
    raise InputError("the config has no constant load torque (give load.resisting_torque or load.vehicle)")
