"""Config keys that a fit estimates: their place in the model's parameter vector, value and bounds.

A fit key is a dotted config key of a number the model uses (``load.flywheel_inertia``,
``load.damping``, ``operating_point.mean_effective_pressure``, ...). :func:`fit_keys` checks
each against the config and returns where it sits in ``p``, its current value and the bounds
of its physical range; any other key is an :class:`InputError` naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError
from ..models import EngineModel

# name parts of the quantities that cannot be negative (config keys; docs/config.md)
_NON_NEGATIVE = ("inertia", "mass", "stiffness", "damping", "bore", "radius", "length", "area", "density", "pressure",
                 "gravity", "ratio", "final_drive", "resistance", "coefficient", "crankpin", "cg")
_ABOVE_ONE = ("engine.compression_ratio", "engine.polytropic_index")


@dataclass(frozen=True)
class FitKey:
    """A parameter to fit: ``key`` at ``index`` of the parameter vector, ``value`` (SI) and bounds."""

    key: str
    index: int
    value: float
    lower: float
    upper: float


def key_bounds(key: str) -> tuple[float, float]:
    """The physical range ``(lower, upper)`` of the number at a dotted config key (SI)."""
    if key in _ABOVE_ONE:
        return 1.0, math.inf
    if key.startswith("operating_point.misfire."):
        return 0.0, 1.0
    if key.startswith("sensor.") or key.endswith(".grade") or key.endswith(".constant") or key.endswith(".linear") \
            or key.endswith(".quadratic"):
        return -math.inf, math.inf
    leaf = key.rsplit(".", 1)[-1]
    if any(part in leaf for part in _NON_NEGATIVE):
        return 0.0, math.inf
    return -math.inf, math.inf


def fit_keys(model: EngineModel, keys: Sequence[str], p: np.ndarray | None = None) -> list[FitKey]:
    """The :class:`FitKey` of every key (in order, each once) at the parameters ``p`` (default ``model.p0``).

    Raises
    ------
    InputError
        For a key that is not in the config, not a number, not used by this model, given twice,
        or whose value lies outside its bounds (e.g. a negative inertia).
    """
    p = model.p0 if p is None else np.asarray(p, dtype=float)
    names = model.parameter_names
    out: list[FitKey] = []
    for key in keys:
        if not isinstance(key, str) or not key:
            raise InputError(f"fit: expected dotted config keys, got {key!r}")
        if key in (k.key for k in out):
            raise InputError(f"fit: {key} given twice")
        if key not in names:
            raise InputError(f"fit: {_why_not(model, key)}")
        index = names.index(key)
        lower, upper = key_bounds(key)
        value = float(p[index])
        if not lower <= value <= upper:
            raise InputError(f"fit: {key} = {value:g} lies outside its range [{lower:g}, {upper:g}]")
        out.append(FitKey(key=key, index=index, value=value, lower=lower, upper=upper))
    return out


def _why_not(model: EngineModel, key: str) -> str:
    """Why ``key`` is no parameter of ``model``: not in the config, not a number, or unused."""
    node = model.config.model_dump(mode="json")
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return f"{key}: no such config key (numeric keys of this config: {', '.join(model.parameter_names)})"
        node = node[part]
    if node is None:
        return f"{key}: not set in this config, so this model does not use it"
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        return f"{key}: not a numeric config key (its value is {node!r})"
    return f"{key}: this model does not use it"
