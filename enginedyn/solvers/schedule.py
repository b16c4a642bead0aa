"""Per-cycle misfire levels, a load step and parameter ramps for transient simulations
(docs/usage.md section 4).

Engine cycle ``k`` (from 0) is the 720 deg of crank angle ``[720 k, 720 (k + 1))`` from cylinder
1's firing TDC. Cylinder ``j`` fires in cycle ``k`` at ``720 k + phi_j``, and the level of that
firing is the schedule's level of cylinder ``j`` in cycle ``k``: it switches at the cylinder's own
firing TDC, where the piston stands still, so the gas torque stays continuous and the
integrator needs no restart. In the model the level of cylinder j is a function of its throw
angle, ``m_j(floor((theta_j - phi_j) / 4 pi))``; cycles the schedule does not list keep the
config's level (or the ``parameters`` entry ``operating_point.misfire.J``).

The schedule file is a CSV (``#`` comment lines allowed)::

    cycle,1,2,3,4
    2,1,,,
    5:7,0.5,0.5,,
    12:,1,1,1,1

a header ``cycle`` followed by cylinder numbers (any subset, in any order), then one row per
cycle ``K``, inclusive range ``A:B`` or open range ``A:`` (cycle A and every later one); a level in
[0, 1] per listed cylinder, an empty cell keeping the config's level.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from ..errors import InputError
from ..physics.cycle import CYCLE


@dataclass(frozen=True)
class MisfireSchedule:
    """Rows ``(first, last, levels)``: cycles ``first..last`` (``last`` None: no end) with one level
    per cylinder (``None``: the config's). Hashable (a cache key of the integrator)."""

    cylinders: int
    rows: tuple[tuple[int, int | None, tuple[float | None, ...]], ...]

    def __post_init__(self):
        spans = sorted(self.rows, key=lambda r: r[0])
        for (a, b, levels), (c, _, _) in zip(spans, spans[1:]):
            if b is None or c <= b:
                raise InputError(f"misfire_schedule: the rows of cycles {_span(a, b)} and {c} overlap")
        for a, b, levels in self.rows:
            if a < 0 or (b is not None and b < a):
                raise InputError(f"misfire_schedule: the row of cycles {_span(a, b)}: need 0 <= first <= last")
            if len(levels) != self.cylinders:
                raise InputError(f"misfire_schedule: the row of cycles {_span(a, b)}: {len(levels)} levels for {self.cylinders} cylinders")
            bad = [v for v in levels if v is not None and not 0.0 <= v <= 1.0]
            if bad:
                raise InputError(f"misfire_schedule: the row of cycles {_span(a, b)}: levels {bad} outside [0, 1]")

    @classmethod
    def from_mapping(cls, cylinders: int, rows: Mapping[int | str, Sequence[float | None]]) -> "MisfireSchedule":
        """``{cycle or "A:B" or "A:": levels per cylinder}`` (None keeps the config's level)."""
        out = []
        for spec, levels in rows.items():
            first, last = _parse_span(str(spec), "misfire_schedule")
            out.append((first, last, tuple(None if v is None else float(v) for v in levels)))
        return cls(cylinders, tuple(out))

    @classmethod
    def read(cls, path: str | Path, cylinders: int) -> "MisfireSchedule":
        """The schedule CSV of the module docstring for an engine of ``cylinders`` cylinders."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise InputError(f"misfire_schedule: {path}: {exc.strerror or exc}") from None
        lines = [(i, line) for i, line in enumerate(text.splitlines(), 1) if line.strip() and not line.lstrip().startswith("#")]
        if not lines:
            raise InputError(f"misfire_schedule: {path}: empty")
        header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
        if header[0] != "cycle" or len(header) < 2:
            raise InputError(f"misfire_schedule: {path}: the header must be 'cycle' and cylinder numbers, e.g. cycle,1,2,3,4")
        columns = []
        for name in header[1:]:
            if not name.isdigit() or not 1 <= int(name) <= cylinders or int(name) - 1 in columns:
                raise InputError(f"misfire_schedule: {path}: column {name!r}: not a cylinder number 1..{cylinders} "
                                 "(each at most once)")
            columns.append(int(name) - 1)
        rows = []
        for number, line in lines[1:]:
            cells = [c.strip() for c in next(csv.reader([line]))]
            where = f"misfire_schedule: {path}, line {number}"
            if len(cells) != len(header):
                raise InputError(f"{where}: {len(cells)} cells for {len(header)} columns")
            first, last = _parse_span(cells[0], where)
            levels: list[float | None] = [None] * cylinders
            for j, cell in zip(columns, cells[1:]):
                if cell:
                    try:
                        levels[j] = float(cell)
                    except ValueError:
                        raise InputError(f"{where}: level {cell!r} of cylinder {j + 1} is not a number") from None
            rows.append((first, last, tuple(levels)))
        try:
            return cls(cylinders, tuple(rows))
        except InputError as exc:
            raise InputError(str(exc).replace("misfire_schedule:", f"misfire_schedule: {path}:", 1)) from None

    def levels(self, cycle, base) -> np.ndarray:
        """Levels (..., N) of the cycles ``cycle`` (..., N) of each cylinder, ``base`` (N,) where none is listed."""
        cycle = np.asarray(cycle)
        out = np.broadcast_to(np.asarray(base, dtype=float), cycle.shape).copy()
        for first, last, levels in self.rows:
            inside = (cycle >= first) & (cycle <= (math.inf if last is None else last))
            for j, v in enumerate(levels):
                if v is not None:
                    out[..., j] = np.where(inside[..., j], v, out[..., j])
        return out

    def symbolic_level(self, j: int, cycle, base):
        """The level of cylinder ``j`` (0-based) in the (symbolic) cycle ``cycle``, ``base`` elsewhere."""
        level = base
        for first, last, levels in self.rows:
            if levels[j] is not None:
                inside = cycle >= first if last is None else ca.logic_and(cycle >= first, cycle <= last)
                level = ca.if_else(inside, levels[j], level)
        return level

    def summary(self) -> list[dict]:
        """The rows as ``{"cycles": "A:B", "misfire": [...]}`` (None: the config's level)."""
        return [{"cycles": _span(a, b), "misfire": list(levels)} for a, b, levels in self.rows]


def cylinder_cycles(angles, firing_angles) -> np.ndarray:
    """Cycle ``floor((theta_j - phi_j) / 4 pi)`` of each cylinder's current firing from its throw
    angles ``angles`` (..., N) [rad] and firing angles ``phi_j`` (N,) [rad]."""
    return np.floor((np.asarray(angles, dtype=float) - np.asarray(firing_angles, dtype=float)) / CYCLE)


def _span(first: int, last: int | None) -> str:
    return f"{first}:" if last is None else (str(first) if last == first else f"{first}:{last}")


def _parse_span(text: str, where: str) -> tuple[int, int | None]:
    a, sep, b = text.strip().partition(":")
    try:
        first = int(a)
        last = first if not sep else (None if not b.strip() else int(b))
    except ValueError:
        raise InputError(f"{where}: cycle {text!r}: expected K, A:B or A:") from None
    return first, last


@dataclass(frozen=True)
class LoadStep:
    """At ``time`` [s] the constant load torque beta0 becomes ``torque`` [N m]."""

    time: float
    torque: float


@dataclass(frozen=True)
class ParameterRamp:
    """The parameter entry ``key`` goes linearly from ``start`` to ``stop`` (SI) over the first
    ``duration`` [s] of a run and then stays at ``stop``: ``p(t) = start + (stop - start) min(t /
    duration, 1)``. Hashable (a cache key of the integrator)."""

    key: str
    start: float
    stop: float
    duration: float

    def __post_init__(self):
        for name in ("start", "stop", "duration"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"ramp {self.key}: {name} must be a finite number, got {value!r}")
        if self.duration <= 0:
            raise InputError(f"ramp {self.key}: the duration must be positive, got {self.duration:g} s")

    @classmethod
    def parse(cls, text: str, value_of) -> "ParameterRamp":
        """``KEY=START:STOP:DURATION``, e.g. ``operating_point.mean_effective_pressure=5 bar:8 bar:600 s``:
        ``value_of(key, text)`` gives START and STOP in SI; DURATION is in s or has a unit."""
        from ..units import to_si

        key, sep, rest = text.partition("=")
        parts = rest.split(":")
        if not sep or not key.strip() or len(parts) != 3 or not all(q.strip() for q in parts):
            raise InputError(f"ramp {text!r}: expected KEY=START:STOP:DURATION, "
                             "e.g. operating_point.mean_effective_pressure=5e5:8e5:600")
        key = key.strip()
        try:
            duration = to_si(parts[2], "s")
        except ValueError as exc:
            raise InputError(f"ramp {text!r}: duration {parts[2].strip()!r}: {exc}") from None
        return cls(key, value_of(key, parts[0]), value_of(key, parts[1]), duration)

    def value(self, t):
        """The entry at times ``t`` [s] (array or float)."""
        return self.start + (self.stop - self.start) * np.clip(np.asarray(t, dtype=float) / self.duration, 0.0, 1.0)

    def symbolic_value(self, t):
        """The entry at the (symbolic) time ``t`` [s]."""
        return self.start + (self.stop - self.start) * ca.fmin(ca.fmax(t / self.duration, 0.0), 1.0)

    def summary(self) -> dict:
        """``{"key", "start", "stop", "duration_s"}`` (SI)."""
        return {"key": self.key, "start": self.start, "stop": self.stop, "duration_s": self.duration}
