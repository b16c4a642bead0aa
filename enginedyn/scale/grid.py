"""Grids of operating points and design parameters: ``KEY=START:STOP:N`` specs and CSV point lists.

Keys are the dotted config keys of the model's parameters (``enginedyn.parameter_table``);
values are numbers in SI or quantities with units (``"2 bar"``), converted as ``--set`` does.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import ConfigError, InputError


def parameter_value(config, key: str, text, what: str = "grid") -> float:
    """The SI value of ``text`` (a number, or a quantity with units) for the parameter ``key``.

    Parameters
    ----------
    config : Config
        The config whose parameter ``key`` is.
    key : str
        Dotted config key of a numeric model parameter.
    text : str or float
        The value; with units it is converted to the key's SI unit.
    what : str
        The argument named in an error message.

    Returns
    -------
    float
        The value [SI unit of ``key``].
    """
    from ..models import parameter_table

    table = parameter_table(config)
    if key not in table:
        raise InputError(f"{what}: {key}: not a numeric parameter of this config; one of: {', '.join(table)}")
    if isinstance(text, (int, float, np.floating)):
        return float(text)
    try:
        return float(parameter_table(config.with_overrides({key: text}))[key])
    except ConfigError as exc:
        raise InputError(f"{what}: {key}={text!r}: {exc}") from None


def parse_axis(config, spec: str) -> tuple[str, np.ndarray]:
    """One grid axis from ``"KEY=START:STOP:N"`` (N equally spaced values, ends included).

    Parameters
    ----------
    config : Config
        The config whose parameter the key is.
    spec : str
        E.g. ``"operating_point.mean_effective_pressure=2 bar:8 bar:7"``; ``N = 1`` gives START.

    Returns
    -------
    key : str
    values : ndarray
        The axis values [SI].
    """
    key, sep, rest = str(spec).partition("=")
    parts = rest.split(":")
    if not sep or not key.strip() or len(parts) != 3:
        raise InputError(f"grid: {spec!r}: expected KEY=START:STOP:N")
    key = key.strip()
    try:
        n = int(parts[2])
    except ValueError:
        raise InputError(f"grid: {spec!r}: N must be an integer, got {parts[2]!r}") from None
    if n < 1:
        raise InputError(f"grid: {spec!r}: N must be at least 1, got {n}")
    start = parameter_value(config, key, parts[0].strip())
    stop = parameter_value(config, key, parts[1].strip())
    return key, np.linspace(start, stop, n) if n > 1 else np.array([start])


def parse_grid(config, grid) -> dict[str, np.ndarray]:
    """The axes of a grid: ``{key: values [SI]}`` in the order given (the last varies fastest).

    Parameters
    ----------
    config : Config
        The config whose parameters the keys are.
    grid : sequence of str, or mapping
        ``"KEY=START:STOP:N"`` specs, or ``{key: values}`` (numbers in SI or quantities with units).

    Returns
    -------
    dict
        ``{key: ndarray}``.
    """
    if isinstance(grid, str):
        grid = [grid]
    axes: dict[str, np.ndarray] = {}
    items = grid.items() if isinstance(grid, Mapping) else [parse_axis(config, spec) for spec in grid]
    for key, values in items:
        if key in axes:
            raise InputError(f"grid: {key} given twice")
        values = np.atleast_1d(np.asarray([parameter_value(config, key, v) for v in np.atleast_1d(values)], dtype=float))
        if values.size < 1:
            raise InputError(f"grid: {key}: no values")
        axes[key] = values
    if not axes:
        raise InputError("grid: no axis given (KEY=START:STOP:N)")
    return axes


def read_points(config, path: str | Path) -> tuple[list[str], np.ndarray]:
    """Points from a CSV file whose header names the keys, one point per row.

    Parameters
    ----------
    config : Config
        The config whose parameters the keys are.
    path : str or Path
        The CSV file; cells are numbers in SI or quantities with units.

    Returns
    -------
    keys : list of str
    values : ndarray
        Shape (points, keys) [SI].
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"points: {path}: cannot read ({exc.__class__.__name__})") from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if len(rows) < 2:
        raise InputError(f"points: {path}: expected a header of keys and at least one row of values")
    keys = [k.strip() for k in rows[0]]
    from ..models import parameter_table

    table = parameter_table(config)
    unknown = [k for k in keys if k not in table]
    if unknown:
        raise InputError(f"points: {path}: unknown column(s) {', '.join(unknown)}; the header names parameters "
                         f"such as {', '.join(list(table)[:3])}")
    if len(set(keys)) != len(keys):
        raise InputError(f"points: {path}: a column appears twice")
    values = np.empty((len(rows) - 1, len(keys)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(keys):
            raise InputError(f"points: {path}: row {i + 2} has {len(row)} cells, the header {len(keys)}")
        for j, (key, cell) in enumerate(zip(keys, row)):
            cell = cell.strip()
            try:
                values[i, j] = float(cell)
            except ValueError:
                values[i, j] = parameter_value(config, key, cell, what="points")
    return keys, values


def grid_points(axes: Mapping[str, Sequence[float]]) -> np.ndarray:
    """Every point of the product grid, the last axis fastest: shape (points, axes)."""
    mesh = np.meshgrid(*[np.asarray(v, dtype=float) for v in axes.values()], indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])
