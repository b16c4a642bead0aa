"""Packed vectors with named parts: the NLP parameter vectors of the solvers.

A CasADi NLP takes its parameters as one vector. A :class:`VectorLayout` owns the order and
sizes of the parts, packs NumPy parts into one vector, unpacks a NumPy or CasADi vector into
named parts, and makes the symbols of the parts (so the symbolic and the numeric side share one
definition and no caller slices by hand).
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class VectorLayout:
    """Parts ``fields`` (name, size) of one vector, in order."""

    name: str
    fields: tuple[tuple[str, int], ...]

    @cached_property
    def parts(self) -> type:
        """The named tuple of the parts (attribute access by part name)."""
        return namedtuple(self.name, [f for f, _ in self.fields])

    @cached_property
    def slices(self) -> dict[str, slice]:
        ends = np.cumsum([0] + [n for _, n in self.fields])
        return {f: slice(int(a), int(b)) for (f, _), a, b in zip(self.fields, ends[:-1], ends[1:])}

    @property
    def size(self) -> int:
        return int(sum(n for _, n in self.fields))

    def pack(self, *values, **named) -> np.ndarray:
        """One vector from the parts, given in order or by name (each of its part's size)."""
        if values and named:
            raise TypeError(f"{self.name}.pack: give the parts in order or by name, not both")
        if named:
            missing = [f for f, _ in self.fields if f not in named]
            unknown = sorted(set(named) - {f for f, _ in self.fields})
            if missing or unknown:
                raise TypeError(f"{self.name}.pack: missing parts {missing}, unknown parts {unknown}")
            values = tuple(named[f] for f, _ in self.fields)
        if len(values) != len(self.fields):
            raise TypeError(f"{self.name}.pack: expected {len(self.fields)} parts, got {len(values)}")
        arrays = [np.atleast_1d(np.asarray(v, dtype=float)).ravel() for v in values]
        for (f, n), a in zip(self.fields, arrays):
            if a.size != n:
                raise ValueError(f"{self.name}.pack: part {f} has {a.size} entries, expected {n}")
        return np.concatenate(arrays) if arrays else np.zeros(0)

    def unpack(self, vector):
        """The named parts of a packed vector (NumPy views, or CasADi slices of a symbol)."""
        return self.parts(*(vector[s] for s in self.slices.values()))

    def symbols(self) -> tuple[ca.MX, tuple]:
        """``(vector, parts)``: an MX symbol of the whole vector and its parts as slices of it."""
        vector = ca.MX.sym(self.name, self.size)
        return vector, self.unpack(vector)

    def replace(self, vector: np.ndarray, **parts) -> np.ndarray:
        """A copy of the packed ``vector`` with some parts replaced."""
        out = np.array(vector, dtype=float)
        for f, value in parts.items():
            out[self.slices[f]] = value
        return out
