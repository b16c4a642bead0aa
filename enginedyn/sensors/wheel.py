"""Crank wheels: tooth positions of missing-tooth wheels (60-2, 36-1, 36-2-1, ...) and explicit angle lists.

A wheel has ``positions`` equally spaced tooth positions per revolution (the pitch is
360/positions deg) of which some are absent: the gaps. Tooth 0 is the first tooth after the
main gap (the first one named: the 2 of ``36-2-1``); further gaps are spread evenly round the
wheel, gap g ending before position ``round(g * positions / gaps)``. An explicit list of tooth
angles [deg] is placed on the nearest regular grid (its smallest step), its own angles kept as
the nominal ones. Every angle here is a wheel angle from tooth 0 (the trace's crank angle is this
minus the TDC offset, docs/decode.md).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

GRID_TOLERANCE = 0.25  # an explicit angle may sit this many pitches off its grid position


@dataclass(frozen=True)
class CrankWheel:
    """``positions`` tooth positions per revolution, teeth at the ``present`` ones (0 = first after the main gap)."""

    positions: int = 60
    present: tuple[int, ...] = tuple(range(58))
    angles_deg: tuple[float, ...] | None = None  # nominal wheel angle of every tooth [deg]; None: position * pitch
    name: str = "60-2"

    @classmethod
    def parse(cls, text: str) -> "CrankWheel":
        """``"60-2"``, ``"36-2-1"`` (positions-missing[-missing...]), ``"36"`` or a list of tooth angles ``"0,10,20,..."`` [deg]."""
        text = str(text).strip()
        if text.count(",") >= 2:
            return cls.from_angles([_float(v, text) for v in text.split(",")], name=text)
        m = re.fullmatch(r"(\d+)((?:\s*-\s*\d+)*)", text)
        if not m:
            raise InputError(f"wheel {text!r}: expected POSITIONS-MISSING such as 60-2 or 36-2-1, or tooth angles 0,6,12,... [deg]")
        positions = int(m.group(1))
        gaps = [int(g) for g in re.findall(r"\d+", m.group(2))]
        return cls.from_gaps(positions, gaps, name=text.replace(" ", ""))

    @classmethod
    def from_gaps(cls, positions: int, gaps: list[int], name: str | None = None) -> "CrankWheel":
        """A wheel of ``positions`` with gaps of ``gaps[g]`` missing teeth, the first before tooth 0."""
        label = name or "-".join(map(str, [positions, *gaps]))
        if positions < 4:
            raise InputError(f"wheel {label!r}: need at least 4 positions")
        absent = set()
        for g, m in enumerate(gaps):
            end = round(g * positions / len(gaps))  # the gap ends before this position
            if m < 0:
                raise InputError(f"wheel {label!r}: a negative gap")
            absent.update((end - 1 - i) % positions for i in range(m))
        if len(absent) != sum(gaps):
            raise InputError(f"wheel {label!r}: the gaps overlap")
        present = tuple(i for i in range(positions) if i not in absent)
        if len(present) < 3:
            raise InputError(f"wheel {label!r}: need at least 4 positions and at least 3 teeth left")
        return cls(positions, present, None, label)

    @classmethod
    def from_angles(cls, angles_deg, name: str | None = None) -> "CrankWheel":
        """A wheel from the angles of its teeth [deg, one revolution, increasing]; tooth 0 follows the largest step."""
        a = np.asarray(angles_deg, dtype=float)
        label = name or ",".join(f"{v:g}" for v in a)
        if a.size < 3 or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0) or a[-1] - a[0] >= 360.0:
            raise InputError(f"wheel {label!r}: need at least 3 increasing tooth angles within one revolution [deg]")
        steps = np.diff(np.append(a, a[0] + 360.0))  # step after tooth i
        first = (int(np.argmax(steps)) + 1) % a.size  # the tooth after the largest step
        rel = np.mod(np.roll(a, -first) - a[first], 360.0)
        positions = int(round(360.0 / steps.min()))
        grid = 360.0 / positions
        index = np.round(rel / grid).astype(int)
        if np.any(np.abs(rel - index * grid) > GRID_TOLERANCE * grid) or np.unique(index).size != index.size:
            raise InputError(f"wheel {label!r}: the tooth angles are not on a regular grid of {grid:g} deg "
                             f"(within {GRID_TOLERANCE} of a pitch)")
        return cls(positions, tuple(int(i) for i in index), tuple(float(v) for v in rel), label)

    @classmethod
    def from_present(cls, positions: int, present) -> "CrankWheel":
        """A wheel from its present positions, rotated so that tooth 0 follows the largest gap; named N-M1-M2..."""
        p = np.sort(np.asarray(list(present), dtype=int) % positions)
        steps = np.diff(np.append(p, p[0] + positions))
        first = (int(np.argmax(steps)) + 1) % p.size
        rel = tuple(int(v) for v in np.mod(np.roll(p, -first) - p[first], positions))
        gaps = [int(s - 1) for s in np.diff(np.append(rel, positions)) if s > 1]
        gaps = gaps[-1:] + gaps[:-1]  # the main gap (before tooth 0) first
        return cls(positions, rel, None, "-".join(map(str, [positions, *gaps])))

    @property
    def pitch(self) -> float:
        """Nominal angle between neighbouring tooth positions [rad]."""
        return 2 * math.pi / self.positions

    @property
    def teeth(self) -> int:
        return len(self.present)

    @property
    def missing(self) -> int:
        return self.positions - self.teeth

    @property
    def tooth_angles_deg(self) -> np.ndarray:
        """Nominal wheel angle of every tooth [deg], tooth 0 at 0."""
        if self.angles_deg is not None:
            return np.asarray(self.angles_deg, dtype=float)
        return np.asarray(self.present, dtype=float) * (360.0 / self.positions)

    @property
    def mask(self) -> np.ndarray:
        """(positions,) True where a tooth is."""
        m = np.zeros(self.positions, dtype=bool)
        m[list(self.present)] = True
        return m

    @property
    def gap_count(self) -> int:
        """Gaps per revolution."""
        return int(np.sum(np.diff(np.append(self.present, self.positions)) > 1))

    def edges(self, revolutions: int) -> np.ndarray:
        """Nominal edge angles [rad] over ``revolutions`` revolutions from 0."""
        per_rev = np.radians(self.tooth_angles_deg)
        return (per_rev[None, :] + 2 * math.pi * np.arange(revolutions)[:, None]).ravel()


def _float(text: str, whole: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise InputError(f"wheel {whole!r}: {text.strip()!r} is not an angle [deg]") from None
