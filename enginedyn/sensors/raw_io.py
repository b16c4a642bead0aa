"""Raw crank-sensor recordings: delimited text or MDF4, their format detected from the content.

Three kinds (docs/decode.md): ``analog`` (a time column and sampled voltages: VR or Hall),
``edges`` (a logic analyser's or logger's rows of time and two-level channel states) and
``times`` (one column of edge times [s]). Text files may be tab-, comma-, semicolon- or
whitespace-separated, with or without a header row, with a decimal point or a decimal comma;
lines starting with ``#`` are comments. Columns are numbered from 1 as they stand in the file
or named by their header text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

KINDS = ("analog", "edges", "times")
_NUMBER = re.compile(r"^[-+]?(\d+([.,]\d*)?|[.,]\d+)([eE][-+]?\d+)?$")


@dataclass(frozen=True)
class RawRecording:
    """Columns of a raw recording in file order (``names``), the kind, and where it came from."""

    kind: str
    names: list[str]
    columns: dict[str, np.ndarray]
    source: str
    fmt: dict = field(default_factory=dict)  # how the text was read: separator, decimal, header

    def column(self, spec: str | int | None, default: int | None, what: str) -> str | None:
        """The column named or numbered (from 1) by ``spec``; ``default`` (a number) when None."""
        if spec is None:
            if default is None:
                return None
            spec = default
        text = str(spec).strip()
        if text in self.columns:
            return text
        if text.isdigit():
            j = int(text)
            if 1 <= j <= len(self.names):
                return self.names[j - 1]
            raise InputError(f"{what}: column {j} does not exist; {self.source} has {len(self.names)} "
                             f"({', '.join(self.names)})")
        raise InputError(f"{what}: no column {text!r} in {self.source} (columns: {', '.join(self.names)})")


def read_raw(path: str | Path, fmt: str | None = None, *, time_channel=None, channel=None) -> RawRecording:
    """Read a raw recording; ``fmt`` (``analog``, ``edges``, ``times``) forces the kind, else it is detected."""
    path = Path(path)
    if fmt is not None and fmt not in KINDS:
        raise InputError(f"format: expected one of {', '.join(KINDS)}, got {fmt!r}")
    if not path.is_file():
        raise InputError(f"{path}: no such recording")
    with path.open("rb") as fh:
        magic = fh.read(8)
    if magic.startswith(b"MDF") or path.suffix.lower() in (".mf4", ".mdf"):
        names, columns, info = _read_mdf(path)
    else:
        names, columns, info = _read_text(path)
    rec = RawRecording(kind="", names=names, columns=columns, source=str(path), fmt=info)
    kind = fmt or _detect_kind(rec, time_channel, channel)
    return RawRecording(kind=kind, names=names, columns=columns, source=str(path), fmt=info)


def _detect_kind(rec: RawRecording, time_channel, channel) -> str:
    if len(rec.names) == 1:
        return "times"
    t_name = rec.column(time_channel, 1, "time_channel")
    c_name = rec.column(channel, next(i for i, n in enumerate(rec.names, 1) if n != t_name), "channel")
    values = rec.columns[c_name]
    distinct = np.unique(values[: min(values.size, 200_000)])
    return "edges" if distinct.size <= 2 else "analog"


def _sniff(lines: list[str]) -> tuple[str, str]:
    """(separator, decimal) from the first data lines."""
    sample = lines[-1]
    if "\t" in sample:
        sep = "\t"
    elif ";" in sample:
        sep = ";"
    elif "," in sample:
        tokens = sample.split()
        sep = r"\s+" if len(tokens) > 1 and all(t.count(",") <= 1 for t in tokens) and "." not in sample else ","
    else:
        sep = r"\s+"
    cells = [c for line in lines for c in re.split(sep, line.strip()) if c]
    decimal = "," if sep != "," and any("," in c for c in cells) and not any("." in c for c in cells if _NUMBER.match(c)) else "."
    return sep, decimal


def _read_text(path: Path) -> tuple[list[str], dict[str, np.ndarray], dict]:
    import pandas as pd

    try:
        with path.open(encoding="utf-8", errors="replace") as fh:
            head = []  # (physical line index, text) of the first lines that are not blank or comments
            for n, line in enumerate(fh):
                if line.strip() and not line.lstrip().startswith("#"):
                    head.append((n, line.rstrip("\r\n")))
                if len(head) >= 60:
                    break
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    if not head:
        raise InputError(f"{path}: empty recording")
    texts = [text for _, text in head]
    sep, decimal = _sniff(texts[-5:] if len(texts) > 5 else texts[1:] or texts)
    cells = [[c.strip().strip('"') for c in re.split(sep, text.strip()) if c.strip()] for text in texts]
    numeric = [bool(row) and all(_NUMBER.match(c) for c in row) for row in cells]
    if not any(numeric):
        raise InputError(f"{path}: no rows of numbers in its first {len(head)} lines")
    data = numeric.index(True)
    top = data - 1  # the header: the line before the data, or before a row of units
    if top >= 1 and all(c[:1] in "([" for c in cells[top]):
        top -= 1
    header = top >= 0
    skip = [n for n, _ in head[: top if header else data]]  # a DAQ's preamble lines
    single = all(len(row) == 1 for row, is_data in zip(cells, numeric) if is_data)
    if single and header and len(cells[top]) > 1:  # one column whose header has spaces ("t [ms]")
        skip.append(head[top][0])
        header, single_name = False, texts[top].strip()
    else:
        single_name = None
    try:
        frame = pd.read_csv(path, sep=sep, decimal=decimal, header=0 if header else None, comment="#",
                            skip_blank_lines=True, engine="c", low_memory=False, skiprows=skip)
        if single_name is not None:
            frame.columns = [single_name]
            header = True
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not a readable delimited text recording ({str(exc).splitlines()[0]})") from None
    frame = frame.dropna(axis=1, how="all")
    names = [str(c).strip() for c in frame.columns] if header else [f"column {j}" for j in range(1, frame.shape[1] + 1)]
    units = {name: _unit(name) for name in names}
    first_line = head[data][0] + 1  # of the first data row, counted from 1
    if header and len(frame) and all(not _NUMBER.match(str(v).strip()) for v in frame.iloc[0]):
        # a row of units under the header (an oscilloscope's "(ms)", "(V)")
        units = {name: _unit(str(v)) or units[name] for name, v in zip(names, frame.iloc[0])}
        frame = frame.iloc[1:]
    columns = {}
    for name, col in zip(names, frame.columns):
        series = frame[col]
        values = pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64, copy=True)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            text = series.astype(str).str.strip().str.lower()
            over = text.isin(("∞", "+∞", "inf", "+inf", "infinity", "+infinity")).to_numpy()
            under = text.isin(("-∞", "-inf", "-infinity")).to_numpy()
            values[over], values[under] = np.inf, -np.inf  # over-range markers: the channel is clipped
            bad = np.flatnonzero(np.isnan(values))
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{path}: data row {i + 1} (line {i + first_line}), column {name!r}: not a number "
                             f"({series.iloc[i]!r})")
        columns[name] = values * _SCALE.get(units[name], 1.0) if units[name] in _SCALE else values
    if not columns or next(iter(columns.values())).size < 2:
        raise InputError(f"{path}: fewer than 2 rows of data")
    info = {"separator": {"\t": "tab", ";": "semicolon", ",": "comma"}.get(sep, "whitespace"),
            "decimal": decimal, "header": header}
    return names, columns, info


_SCALE = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}  # time units, to seconds


def _unit(text: str) -> str | None:
    """The time unit named in a header or unit cell: ``Time [ms]``, ``(us)``, ``t/s``; None for any other."""
    m = re.search(r"[\[(/]\s*(s|ms|us|µs|ns)\s*[\])]?\s*$", str(text).strip())
    return m.group(1) if m else None


def _read_mdf(path: Path) -> tuple[list[str], dict[str, np.ndarray], dict]:
    from ..io.traces import open_mdf

    mdf = open_mdf(path)
    names = [n for n in mdf.channels_db if n.lower() not in ("t", "time")]
    if not names:
        raise InputError(f"{path}: no channels")
    first = mdf.get(names[0])
    columns = {"time": np.asarray(first.timestamps, dtype=np.float64)}
    for name in names:
        signal = mdf.get(name)
        if signal.samples.size != columns["time"].size:
            signal = signal.interp(columns["time"])
        columns[name] = np.asarray(signal.samples, dtype=np.float64)
    return ["time", *names], columns, {"separator": "mdf4", "decimal": ".", "header": True}


def check_time(time: np.ndarray, name: str, source: str, strict: bool) -> None:
    """InputError when the time column goes backwards (or, ``strict``, stands still), naming the row."""
    step = np.diff(time)
    bad = np.flatnonzero(step <= 0 if strict else step < 0)
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{source}: time column {name!r} goes backwards at data row {i + 2} "
                         f"({time[i]:.9g} -> {time[i + 1]:.9g} s)")
