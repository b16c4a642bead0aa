"""Measured speed traces (format: docs/identification.md): read CSV or MDF4, validate, write.

Columns: ``crank_angle_deg`` (flywheel angle, cumulative or modulo 720, 0 = firing TDC of
cylinder 1), ``speed_rad_s`` (the mean speed since the previous row), optionally ``time_s``.
A modulo-720 angle is unwrapped. Anything that would give a silently wrong fit is an
:class:`InputError` naming the problem: missing columns, NaN, a non-increasing angle, gaps,
less than one 720 deg cycle, a speed that looks like rpm.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .files import atomic_path, to_jsonable, write_csv

REQUIRED = ("crank_angle_deg", "speed_rad_s")
RPM_PER_RAD_S = 30 / math.pi
MAX_PLAUSIBLE_SPEED = 1500.0  # rad/s (14 300 rpm): a larger median speed is taken for rpm
GAP_FACTOR = 5.0  # an angle step this many times the typical one (beyond the wheel's gap) is a hole


@dataclass(frozen=True)
class Trace:
    """A validated speed trace: cumulative flywheel angle [deg], speed [rad/s], time [s] or None."""

    crank_angle_deg: np.ndarray
    speed_rad_s: np.ndarray
    time_s: np.ndarray | None
    source: str = ""
    phase_known: bool = True  # False: which revolution holds cylinder 1's firing is not known (identify fits both)
    speed_kind: str = "mean"  # "mean": the mean speed since the previous row; "instantaneous": the speed at the row

    @property
    def cycles(self) -> float:
        """Number of 720 deg cycles covered."""
        return float((self.crank_angle_deg[-1] - self.crank_angle_deg[0]) / 720.0)

    def columns(self) -> dict[str, np.ndarray]:
        """The trace's columns by name: ``crank_angle_deg``, ``speed_rad_s`` and, if known, ``time_s``."""
        cols = {"crank_angle_deg": self.crank_angle_deg, "speed_rad_s": self.speed_rad_s}
        if self.time_s is not None:
            cols["time_s"] = self.time_s
        return cols

    def summary(self) -> dict:
        """Where the trace is from, its rows, the cycles covered, the angle range [deg], whether the
        phase is known and what its speeds are (``mean`` since the previous row or ``instantaneous``)."""
        return {"source": self.source, "rows": int(self.speed_rad_s.size), "cycles": self.cycles,
                "crank_angle_deg": [float(self.crank_angle_deg[0]), float(self.crank_angle_deg[-1])],
                "has_time": self.time_s is not None, "phase_known": self.phase_known, "speed_kind": self.speed_kind}

    def to_dict(self) -> dict:
        """JSON-ready full content: ``source`` and the columns."""
        return to_jsonable({"source": self.source, **self.columns()})

    def to_pandas(self):
        """The trace as a ``pandas.DataFrame`` indexed by the cumulative flywheel angle [deg]."""
        import pandas as pd

        return pd.DataFrame(self.columns()).set_index("crank_angle_deg")

    def save(self, path: str | Path) -> Path:
        """Write the columns to a trace file (atomically).

        Parameters
        ----------
        path : str or Path
            The trace file: CSV (10 significant digits), or MDF4 for a ``.mf4`` suffix.

        Returns
        -------
        Path
            The trace file written.
        """
        return write_trace(path, self.columns(), phase_known=self.phase_known, speed_kind=self.speed_kind)

    @classmethod
    def load(cls, path: str | Path) -> "Trace":
        """Read and validate a trace file, as :func:`read_trace`.

        Parameters
        ----------
        path : str or Path
            CSV, or MDF4 (``.mf4``/``.mdf``).

        Returns
        -------
        Trace
            With ``source`` the path.
        """
        return read_trace(path)


def write_trace(path: str | Path, columns: dict[str, np.ndarray], *, phase_known: bool = True,
                speed_kind: str = "mean") -> Path:
    """Trace columns to CSV, or to MDF4 (``.mf4``; channels by column name, time as the master).

    A trace of unknown phase or of instantaneous speeds says so in ``# key: value`` lines before
    the CSV header (in the MDF4 file comment)."""
    path = Path(path)
    meta = _metadata_lines(phase_known, speed_kind)
    if path.suffix.lower() != ".mf4":
        return write_csv(path, columns, comments=meta)
    try:
        from asammdf import MDF, Signal
    except ImportError:
        raise InputError(f"{path}: writing MDF files needs asammdf (pip install 'enginedyn[mdf]')") from None
    time = np.asarray(columns.get("time_s", np.arange(len(columns["speed_rad_s"]), dtype=float)))
    mdf = MDF(version="4.10")
    if meta:
        mdf.header.comment = "\n".join(meta)
    mdf.append([Signal(np.asarray(columns[name], dtype=float), time, name=name, unit=unit)
                for name, unit in (("crank_angle_deg", "deg"), ("speed_rad_s", "rad/s"))])
    with atomic_path(path) as tmp:  # a unique name: runs writing the same trace never share it
        written = Path(mdf.save(tmp, overwrite=True))
        if written != tmp:
            written.replace(tmp)
    return path


SPEED_KINDS = ("mean", "instantaneous")


def _metadata_lines(phase_known: bool, speed_kind: str) -> list[str]:
    if speed_kind not in SPEED_KINDS:
        raise InputError(f"speed_kind: expected mean or instantaneous, got {speed_kind!r}")
    return ([] if phase_known else ["phase_known: false"]) + ([] if speed_kind == "mean" else [f"speed_kind: {speed_kind}"])


def _parse_metadata(lines: list[str], source: str) -> dict:
    """``phase_known`` and ``speed_kind`` from ``key: value`` lines (others are ignored)."""
    meta = {}
    for line in lines:
        key, sep, value = line.strip().lstrip("#").partition(":")
        key, value = key.strip(), value.strip().lower()
        if not sep or key not in ("phase_known", "speed_kind"):
            continue
        if key == "phase_known":
            if value not in ("true", "false"):
                raise InputError(f"{source}: phase_known: expected true or false, got {value!r}")
            meta["phase_known"] = value == "true"
        else:
            if value not in SPEED_KINDS:
                raise InputError(f"{source}: speed_kind: expected mean or instantaneous, got {value!r}")
            meta["speed_kind"] = value
    return meta


def read_trace(path: str | Path, speed_kind: str | None = None) -> Trace:
    """Read and validate a trace from CSV (header row) or MDF4 (``.mf4``/``.mdf``, channels by name).

    Parameters
    ----------
    path : str or Path
        The trace file: columns ``crank_angle_deg`` [deg], ``speed_rad_s`` [rad/s], optionally
        ``time_s`` [s]; ``# phase_known: false`` and ``# speed_kind: instantaneous`` lines
        before the CSV header (the MDF4 file comment) are read.
    speed_kind : str, optional
        ``mean`` (the mean speed since the previous row) or ``instantaneous`` (the speed at the
        row): overrides what the file declares (default: as declared, else mean).

    Returns
    -------
    Trace
        With a cumulative angle; :class:`InputError` names any problem of the file.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such trace file")
    if path.suffix.lower() in (".mf4", ".mdf", ".dat"):
        columns = _read_mdf(path)
    else:
        columns = _read_csv(path)
    meta = columns.pop("_meta", {})
    if speed_kind is not None:
        if speed_kind not in SPEED_KINDS:
            raise InputError(f"speed_kind: expected mean or instantaneous, got {speed_kind!r}")
        meta["speed_kind"] = speed_kind
    return validate_trace(columns, str(path), **meta)


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        with path.open(newline="") as fh:
            lines = fh.readlines()
            comments = [line for line in lines if line.startswith("#")]  # "# key: value" metadata
            reader = csv.reader(line for line in lines if not line.startswith("#"))
            header = [h.strip() for h in next(reader, [])]
            rows = [row for row in reader if row and any(c.strip() for c in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: not a readable CSV trace ({exc})") from None
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)} (header: {', '.join(header) or 'empty'}); "
                         f"need {', '.join(REQUIRED)} and optionally time_s")
    wanted = [c for c in (*REQUIRED, "time_s") if c in header]
    columns = {"_meta": _parse_metadata(comments, str(path))}
    if "speed_kind" in header:  # a column of the kind: its first value counts
        j = header.index("speed_kind")
        columns["_meta"] |= _parse_metadata([f"speed_kind: {rows[0][j] if rows and j < len(rows[0]) else ''}"], str(path))
    for name in wanted:
        j = header.index(name)
        values = []
        for n, row in enumerate(rows, start=2):
            try:
                values.append(float(row[j]))
            except (IndexError, ValueError):
                cell = row[j] if j < len(row) else ""
                raise InputError(f"{path}: line {n}, column {name}: not a number ({cell!r})") from None
        columns[name] = np.array(values)
    return columns


def open_mdf(path: Path):
    """The ``asammdf.MDF`` of an MDF4 file; an :class:`InputError` naming the file when asammdf
    is missing or the file is not readable."""
    try:
        from asammdf import MDF
    except ImportError:
        raise InputError(f"{path}: reading MDF files needs asammdf (pip install 'enginedyn[mdf]')") from None
    try:
        return MDF(str(path))
    except Exception as exc:  # asammdf raises many types for a broken file
        raise InputError(f"{path}: not a readable MDF file ({exc.__class__.__name__}: {exc})") from None


def _read_mdf(path: Path) -> dict[str, np.ndarray]:
    mdf = open_mdf(path)
    names = set(mdf.channels_db)
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise InputError(f"{path}: missing channel(s) {', '.join(missing)}; channels: {', '.join(sorted(names)) or 'none'}")
    columns = {}
    for name in REQUIRED:
        signal = mdf.get(name)
        columns[name] = np.asarray(signal.samples, dtype=float)
        if "time_s" not in columns:
            columns["time_s"] = np.asarray(signal.timestamps, dtype=float)
    if "time_s" in names:
        columns["time_s"] = np.asarray(mdf.get("time_s").samples, dtype=float)
    comment = re.sub(r"<[^>]*>", "\n", str(getattr(mdf.header, "comment", "") or ""))  # the file comment may be XML
    columns["_meta"] = _parse_metadata(comment.splitlines(), str(path))
    return columns


def validate_trace(columns: dict[str, np.ndarray], source: str = "trace", *, phase_known: bool = True,
                   speed_kind: str = "mean") -> Trace:
    """Check a trace's columns and return it with a cumulative angle; InputError names the problem."""
    angle = np.asarray(columns["crank_angle_deg"], dtype=float)
    speed = np.asarray(columns["speed_rad_s"], dtype=float)
    time = columns.get("time_s")
    time = None if time is None else np.asarray(time, dtype=float)
    if angle.size != speed.size or (time is not None and time.size != angle.size):
        raise InputError(f"{source}: columns of different lengths")
    if angle.size < 3:
        raise InputError(f"{source}: {angle.size} rows; a trace needs at least one full 720 deg cycle")
    for name, values in (("crank_angle_deg", angle), ("speed_rad_s", speed), ("time_s", time)):
        if values is not None and not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            raise InputError(f"{source}: {name} is NaN or infinite at row {bad + 1} (of {values.size})")
    angle = _unwrap(angle, source)
    step = np.diff(angle)
    typical = float(np.median(step))
    # a wheel's gap is a few teeth wide; a step much wider than any regular one is missing data
    regular_max = np.percentile(step, 90)
    hole = np.flatnonzero(step > GAP_FACTOR * max(regular_max, typical))
    if hole.size:
        i = int(hole[0])
        raise InputError(f"{source}: gap in the trace between rows {i + 1} and {i + 2} "
                         f"({angle[i]:.3f} to {angle[i + 1]:.3f} deg, typical step {typical:.3g} deg)")
    if angle[-1] - angle[0] < 720.0 - 1e-9 * abs(angle[-1]):
        raise InputError(f"{source}: covers {angle[-1] - angle[0]:.1f} deg; at least one full 720 deg cycle is needed")
    if time is not None and np.any(np.diff(time) <= 0):
        i = int(np.flatnonzero(np.diff(time) <= 0)[0])
        raise InputError(f"{source}: time_s does not increase at row {i + 2}")
    if np.any(speed <= 0):
        i = int(np.flatnonzero(speed <= 0)[0])
        raise InputError(f"{source}: speed_rad_s is {speed[i]:g} at row {i + 1}; the engine must turn forward")
    _check_units(angle, speed, time, source)
    return Trace(crank_angle_deg=angle, speed_rad_s=speed, time_s=time, source=source, phase_known=bool(phase_known),
                 speed_kind=speed_kind)


def _unwrap(angle: np.ndarray, source: str) -> np.ndarray:
    """Cumulative angle from a cumulative or modulo-720 one; a decrease that is not a wrap is an error."""
    step = np.diff(angle)
    wraps = step < 0
    if np.any(wraps):
        # a wrap goes back by about 720; anything else is a non-monotonic angle
        bad = wraps & (np.abs(step + 720.0) > 360.0)
        if np.any(bad) or np.any(angle < 0) or np.any(angle > 720.0 + 1e-9):
            i = int(np.flatnonzero(wraps)[0])
            raise InputError(f"{source}: crank_angle_deg decreases at row {i + 2} ({angle[i]:g} -> {angle[i + 1]:g}) "
                             "and is not a modulo-720 angle wrapping round")
        angle = angle + 720.0 * np.concatenate([[0], np.cumsum(wraps)])
    if np.any(np.diff(angle) <= 0):
        i = int(np.flatnonzero(np.diff(angle) <= 0)[0])
        raise InputError(f"{source}: crank_angle_deg does not increase at row {i + 2} ({angle[i]:g} -> {angle[i + 1]:g})")
    return angle


def _check_units(angle: np.ndarray, speed: np.ndarray, time: np.ndarray | None, source: str) -> None:
    median = float(np.median(speed))
    if time is not None:
        implied = np.radians(angle[-1] - angle[0]) / (time[-1] - time[0])  # mean speed from angle and time [rad/s]
        # the time-weighted mean of the rows: the same as angle / time at any speed history
        mean = float(np.sum(speed[1:] * np.diff(time)) / (time[-1] - time[0]))
        ratio = mean / implied
        if abs(ratio / RPM_PER_RAD_S - 1) < 0.1:
            raise InputError(f"{source}: speed_rad_s looks like rpm (time mean {mean:.4g}, while angle and time give "
                             f"{implied:.4g} rad/s); convert with x pi/30")
        if abs(ratio - 1) > 0.1:
            raise InputError(f"{source}: speed_rad_s (time mean {mean:.4g}) disagrees with angle / time "
                             f"({implied:.4g} rad/s); check the units of the columns")
    elif median > MAX_PLAUSIBLE_SPEED:
        raise InputError(f"{source}: speed_rad_s has median {median:.4g}, which looks like rpm "
                         f"({median / RPM_PER_RAD_S:.4g} rad/s if so); convert with x pi/30")
