"""Result objects of the analyses; save/load JSON + NPZ + CSV. No CasADi here.

Every result has ``summary()`` (the scalar results, as the command line prints them),
``to_dict()`` (its whole content, JSON-ready), ``to_pandas()`` where it is a table, ``save(path)``
(atomic; returns the JSON written) and the classmethod ``load(path)``, which restores an equal
result from what ``save`` wrote.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np

from .errors import InputError
from .io.files import reading, to_jsonable, write_csv, write_json, write_npz


def _float(value) -> float:
    """A float read from JSON, where ``None`` stands for a non-finite value."""
    return float("nan") if value is None else float(value)


def _sidecar(recorded: str | None, default: Path) -> Path:
    """A file written beside a JSON result: at the path the JSON records if that exists, else at ``default``."""
    if recorded is not None and Path(recorded).exists():
        return Path(recorded)
    return default


class Result:
    """Base of the results: :meth:`to_dict`, :meth:`save` and :meth:`load` built on three hooks.

    ``_json()`` is the JSON that :meth:`save` writes (by default the ``summary()``), ``_arrays()``
    the arrays it writes beside the JSON as ``<stem>.npz`` (by default none) and the classmethod
    ``_from_json(data, npz)`` builds the result again from the JSON read and the path of that NPZ.
    """

    def _json(self) -> dict[str, Any]:
        return self.summary()

    def _arrays(self) -> dict[str, np.ndarray]:
        return {}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready full content: the JSON that :meth:`save` writes."""
        return to_jsonable(self._json())

    def save(self, json_path: str | Path) -> Path:
        """Write the JSON result and, where the result has arrays, ``<stem>.npz`` beside it (atomically).

        Parameters
        ----------
        json_path : str or Path
            The JSON file.

        Returns
        -------
        Path
            The JSON written.
        """
        json_path = Path(json_path)
        arrays = self._arrays()
        if arrays:
            write_npz(json_path.with_suffix(".npz"), arrays)
        return write_json(json_path, self._json())

    @classmethod
    def load(cls, json_path: str | Path) -> Self:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        json_path : str or Path
            The JSON file; a result's arrays are read from ``<stem>.npz`` beside it.

        Returns
        -------
        Result
            Of the class ``load`` is called on, equal to the result saved.
        """
        json_path = Path(json_path)
        with reading(json_path, f"{cls.__name__} result"):
            return cls._from_json(json.loads(json_path.read_text()), json_path.with_suffix(".npz"))


@dataclass(frozen=True)
class SimulationResult:
    """Transient history of an engine model.

    Attributes
    ----------
    t
        Sample times [s], shape (m,).
    states
        ``{name: array (m,)}``: angles [rad] and speeds [rad/s].
    outputs
        ``{name: array (m,)}``: speeds, twists, accelerations, torques (model output names).
    info
        Scalar results (the ``simulate`` JSON of docs/usage.md: ``t``, ``mean_speed``, ...): see :meth:`summary`.
    reference
        The angle of the load/flywheel coordinate: ``theta`` (rigid) or ``psi`` (flexible).
    """

    t: np.ndarray
    states: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    info: dict[str, Any] = field(default_factory=dict)
    reference: str = "theta"

    @property
    def mean_speed(self) -> float | None:
        """Mean speed of the load/flywheel over the last 720 deg cycle [rad/s]."""
        return self.info.get("mean_speed")

    def summary(self) -> dict[str, Any]:
        """The scalar results: ``t`` [s], ``mean_speed`` [rad/s], ``stalled``, ``status``, ... (a copy)."""
        return dict(self.info)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready full content: the summary, ``reference``, ``t`` [s] and every history."""
        return to_jsonable({**self.info, "reference": self.reference, "t": self.t, "states": self.states,
                            "outputs": self.outputs})

    def columns(self) -> dict[str, np.ndarray]:
        """Every history as a named column, time first."""
        cols = {"time_s": self.t, "crank_angle_deg": np.degrees(self.states[self.reference])}
        cols.update(self.states)
        cols.update({k: v for k, v in self.outputs.items() if k not in cols})
        return cols

    def order_amplitude(self, output: str, order: float, cycles: int = 1) -> float:
        """Amplitude of engine order ``order`` (per revolution) of a history over its last ``cycles``
        engine cycles: ``|int y exp(-i order a) da| / (2 pi cycles)`` in the reference angle ``a``.

        Parameters
        ----------
        output : str
            Name of an output history.
        order : float
            Engine order (per revolution).
        cycles : int
            Number of 720 deg engine cycles at the end of the history.

        Returns
        -------
        float
            The amplitude, in the unit of the output.
        """
        a, y = self._last_cycles(output, cycles)
        return float(abs(_trapezoid(y * np.exp(-1j * order * a), a)) / (2.0 * np.pi * cycles))

    def cycle_mean(self, output: str, cycles: int = 1) -> float:
        """Mean of a history over its last ``cycles`` engine cycles, weighted by the reference angle.

        Parameters
        ----------
        output, cycles
            As for :meth:`order_amplitude`.

        Returns
        -------
        float
            The mean, in the unit of the output.
        """
        a, y = self._last_cycles(output, cycles)
        return float(_trapezoid(y, a) / (4.0 * np.pi * cycles))

    def _last_cycles(self, output: str, cycles: int) -> tuple[np.ndarray, np.ndarray]:
        """(reference angle, output) over the last ``cycles`` x 720 deg, the start interpolated."""
        angle, y = self.states[self.reference], np.asarray(self.outputs[output], dtype=float)
        start = angle[-1] - 4.0 * np.pi * cycles
        if start < angle[0]:
            raise ValueError(f"{output}: the history holds less than {cycles} engine cycles")
        k = int(np.searchsorted(angle, start, side="right"))
        return np.concatenate([[start], angle[k:]]), np.concatenate([[np.interp(start, angle, y)], y[k:]])

    def to_pandas(self):
        """Histories as a ``pandas.DataFrame`` indexed by time [s]."""
        import pandas as pd

        return pd.DataFrame(self.columns()).set_index("time_s")

    def save(self, directory: str | Path, json_path: str | Path | None = None) -> Path:
        """Write ``histories.csv``, ``histories.npz`` and the summary JSON (atomically).

        Parameters
        ----------
        directory : str or Path
            Directory of ``histories.csv`` and ``histories.npz``.
        json_path : str or Path, optional
            The summary JSON (default ``directory/summary.json``); its ``histories`` entry records
            the two files and which columns are states and outputs.

        Returns
        -------
        Path
            The summary JSON written.
        """
        directory = Path(directory)
        columns = self.columns()
        csv = write_csv(directory / "histories.csv", columns)
        npz = write_npz(directory / "histories.npz", columns)
        histories = {"csv": str(csv), "npz": str(npz), "reference": self.reference,
                     "states": list(self.states), "outputs": list(self.outputs)}
        return write_json(json_path or directory / "summary.json", {**self.info, "histories": histories})

    @classmethod
    def load(cls, path: str | Path) -> "SimulationResult":
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The summary JSON, or the directory that holds it as ``summary.json``.

        Returns
        -------
        SimulationResult
            The histories from ``histories.npz`` (at its recorded path, else beside the JSON).
        """
        path = Path(path)
        json_path = path / "summary.json" if path.is_dir() else path
        with reading(json_path, "simulation result"):
            info = json.loads(json_path.read_text())
            histories = info.pop("histories", {})
            if "states" not in histories:
                raise InputError(f"{json_path}: not a SimulationResult.save JSON (no states in its histories entry)")
            npz = _sidecar(histories.get("npz"), json_path.parent / "histories.npz")
            with np.load(npz, allow_pickle=False) as z:
                states = {name: z[name] for name in histories["states"]}
                outputs = {name: z[name] if name in z.files else states[name] for name in histories["outputs"]}
                t = z["time_s"]
            return cls(t=t, states=states, outputs=outputs, info=info, reference=histories["reference"])


def _trapezoid(y: np.ndarray, x: np.ndarray):
    """Trapezoid rule of samples ``y`` at ``x``."""
    return np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x))


STEADY_KEYS = (
    "converged", "mean_speed", "period", "speed_min", "speed_max", "cyclic_irregularity",
    "twist_max", "stable", "floquet_multipliers",
)


@dataclass(frozen=True)
class PeriodicOrbit(Result):
    """Periodic steady state over one engine cycle (docs/steady_state.md).

    Speeds are those of the load/flywheel (the crank in the rigid model) [rad/s]; ``period`` [s];
    ``twist_max`` = max |theta_N - psi| [rad]; ``floquet_multipliers`` complex, largest first.
    ``waveforms`` holds every model output vs ``crank_angle_deg`` (load angle, 0..720) and
    ``time_s``; ``orbit_s``/``orbit_y`` the orbit states for warm starts. :meth:`load` reads the
    NPZ from the path the JSON records, else from ``<stem>.npz``.
    """

    converged: bool
    mean_speed: float
    period: float
    speed_min: float
    speed_max: float
    cyclic_irregularity: float
    twist_max: float
    stable: bool
    floquet_multipliers: np.ndarray
    status: str = ""
    iterations: int = 0  # newton_steps + ipopt_iterations
    max_residual: float = float("nan")
    solve_time: float = float("nan")
    intervals: int = 0
    degree: int = 0
    model: str = ""
    config_name: str = ""
    parameters: dict[str, float] = field(default_factory=dict)
    newton_steps: int = 0  # condensed Newton steps (docs/steady_state.md)
    ipopt_iterations: int = 0
    ipopt_time: float = 0.0  # [s] in IPOPT
    waveforms: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    orbit_state_names: list[str] = field(default_factory=list, repr=False)
    orbit_s: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    orbit_y: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    mesh: np.ndarray | None = field(default=None, repr=False)  # collocation mesh in the load angle [rad]
    node_values: np.ndarray | None = field(default=None, repr=False)  # (K, d + 1, ny) orbit states at the nodes
    route: str = ""  # how the steady state was found: cold start, warm start, or the continuation that reached it
    self_check: dict[str, Any] = field(default_factory=dict)  # the checks of docs/reliability.md, with their limits
    discretization_error: float | None = None  # relative, against the orbit on twice the intervals (docs/steady_state.md)

    @property
    def mean_speed_rpm(self) -> float:
        """Mean speed [rpm]."""
        return self.mean_speed * 30 / np.pi

    def summary(self) -> dict[str, Any]:
        """The JSON result: the output keys of docs/steady_state.md first, then solver details."""
        mult = np.asarray(self.floquet_multipliers, dtype=complex)
        return {
            "converged": self.converged,
            "mean_speed": self.mean_speed,
            "period": self.period,
            "speed_min": self.speed_min,
            "speed_max": self.speed_max,
            "cyclic_irregularity": self.cyclic_irregularity,
            "twist_max": self.twist_max,
            "stable": self.stable,
            "floquet_multipliers": [[float(m.real), float(m.imag)] for m in mult],
            "mean_speed_rpm": self.mean_speed_rpm,
            "status": self.status,
            "iterations": self.iterations,
            "newton_steps": self.newton_steps,
            "ipopt_iterations": self.ipopt_iterations,
            "ipopt_time_s": self.ipopt_time,
            "max_residual": self.max_residual,
            "solve_time_s": self.solve_time,
            "intervals": self.intervals,
            "degree": self.degree,
            "model": self.model,
            "config": self.config_name,
            "parameters": self.parameters,
            "route": self.route,
            "self_check": self.self_check,
            "discretization_error": self.discretization_error,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready full content: the summary, the waveforms and the orbit states (warm starts)."""
        return to_jsonable({**self.summary(), "waveforms": self.waveforms, "orbit_state_names": self.orbit_state_names,
                            "orbit_s": self.orbit_s, "orbit_y": self.orbit_y, "mesh": self.mesh,
                            "node_values": self.node_values})

    def order_amplitude(self, output: str, order: float) -> float:
        """Amplitude of engine order ``order`` (per revolution) of a waveform, e.g. ``twist_1_load``.

        ``|(2/T) int_0^T y(t) exp(-i order omega t) dt|`` with the mean speed ``omega = 4 pi/T``,
        by the trapezoid rule on the waveform samples in time.

        Parameters
        ----------
        output : str
            Name of a waveform.
        order : float
            Engine order (per revolution).

        Returns
        -------
        float
            The amplitude, in the unit of the waveform.
        """
        t = np.asarray(self.waveforms["time_s"], dtype=float)
        y = np.asarray(self.waveforms[output], dtype=float)
        return float(abs(2.0 / self.period * _trapezoid(y * np.exp(-1j * order * self.mean_speed * t), t)))

    def to_pandas(self):
        """Waveforms as a ``pandas.DataFrame`` indexed by crank angle [deg]."""
        import pandas as pd

        return pd.DataFrame(self.waveforms).set_index("crank_angle_deg")

    def save(self, json_path: str | Path) -> Path:
        """Write the JSON result and, beside it, ``<stem>_waveforms.csv`` and ``<stem>.npz`` (atomically).

        Parameters
        ----------
        json_path : str or Path
            The JSON result; its ``waveforms`` entry records the two other files.

        Returns
        -------
        Path
            The JSON written.
        """
        json_path = Path(json_path)
        csv = write_csv(json_path.with_name(json_path.stem + "_waveforms.csv"), self.waveforms)
        npz = write_npz(json_path.with_suffix(".npz"), self._arrays())
        return write_json(json_path, {**self.summary(), "waveforms": {"csv": str(csv), "npz": str(npz)}})

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {f"waveform/{k}": np.asarray(v) for k, v in self.waveforms.items()}
        arrays.update(orbit_s=self.orbit_s, orbit_y=self.orbit_y, orbit_state_names=np.array(self.orbit_state_names))
        if self.mesh is not None:
            arrays.update(mesh=np.asarray(self.mesh), node_values=np.asarray(self.node_values))
        return arrays

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "PeriodicOrbit":
        with np.load(_sidecar(data.get("waveforms", {}).get("npz"), npz), allow_pickle=False) as z:
            waveforms = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith("waveform/")}
            orbit_s, orbit_y, names = z["orbit_s"], z["orbit_y"], [str(n) for n in z["orbit_state_names"]]
            mesh = z["mesh"] if "mesh" in z.files else None
            node_values = z["node_values"] if "node_values" in z.files else None
        mult = np.array([complex(_float(re), _float(im)) for re, im in data["floquet_multipliers"]], dtype=complex)
        return cls(
            converged=bool(data["converged"]),
            mean_speed=_float(data["mean_speed"]), period=_float(data["period"]),
            speed_min=_float(data["speed_min"]), speed_max=_float(data["speed_max"]),
            cyclic_irregularity=_float(data["cyclic_irregularity"]), twist_max=_float(data["twist_max"]),
            stable=bool(data["stable"]), floquet_multipliers=mult,
            status=data.get("status", ""), iterations=data.get("iterations", 0),
            newton_steps=data.get("newton_steps", 0), ipopt_iterations=data.get("ipopt_iterations", 0),
            ipopt_time=_float(data.get("ipopt_time_s", 0.0)),
            max_residual=_float(data.get("max_residual")), solve_time=_float(data.get("solve_time_s")),
            intervals=data.get("intervals", 0), degree=data.get("degree", 0), model=data.get("model", ""),
            config_name=data.get("config", ""), parameters=data.get("parameters", {}),
            waveforms=waveforms, orbit_state_names=names, orbit_s=orbit_s, orbit_y=orbit_y,
            mesh=mesh, node_values=node_values, route=data.get("route", ""), self_check=data.get("self_check", {}),
            discretization_error=data.get("discretization_error"),
        )


def _output_twist(orbit: PeriodicOrbit) -> str:
    """Name of the twist between the last throw and the load, ``twist_N_load``."""
    return next(k for k in orbit.waveforms if k.startswith("twist_") and k.endswith("_load"))


@dataclass(frozen=True)
class SpecialPoint:
    """A special point of a branch: ``type`` is fold, branch_point, period_doubling, neimark_sacker or stall;
    of a fold or period-doubling curve (:class:`FoldCurve`) cusp, fold_flip or resonance_1_2, with
    the second parameter's ``value2``. Located with error control (docs/continuation.md): its
    ``discretization_error`` (relative) and the mesh's ``intervals``."""

    type: str
    value: float
    mean_speed: float
    note: str = ""
    value2: float | None = None
    discretization_error: float | None = None
    intervals: int | None = None


@dataclass
class Branch(Result):
    """A branch of periodic steady states against one parameter (docs/continuation.md)."""

    parameter: str
    start: float
    stop: float
    config_name: str = ""
    model: str = ""
    points: list[dict] = field(default_factory=list)
    special_points: list[SpecialPoint] = field(default_factory=list)
    wall_time: float = float("nan")
    end: str = "max points"  # why the branch ends: reached stop, returned past start, stall, ...
    cycles: int = 1  # the orbits' period in engine cycles (2: a period-2 branch)

    def add_point(self, orbit: "PeriodicOrbit", value: float, extra: dict | None = None) -> None:
        """Append a point (``extra`` entries, e.g. ``sensitivity``, are stored with it).

        Parameters
        ----------
        orbit : PeriodicOrbit
            The steady state at the point.
        value : float
            The parameter's value there (SI).
        extra : dict, optional
            More entries of the point.
        """
        mult = np.asarray(orbit.floquet_multipliers, dtype=complex)
        self.points.append({
            "value": float(value),
            "mean_speed": orbit.mean_speed,
            "stable": orbit.stable,
            "speed_min": orbit.speed_min,
            "speed_max": orbit.speed_max,
            "twist_max": orbit.twist_max,
            "twist_order_1": orbit.order_amplitude(_output_twist(orbit), 1.0) if orbit.model == "flexible" else 0.0,
            "twist_order_2": orbit.order_amplitude(_output_twist(orbit), 2.0) if orbit.model == "flexible" else 0.0,
            "cyclic_irregularity": orbit.cyclic_irregularity,
            "max_multiplier": float(np.max(np.abs(mult))) if mult.size else float("nan"),
            "floquet_multipliers": [[float(m.real), float(m.imag)] for m in mult],
            **(extra or {}),
        })

    def summary(self) -> dict[str, Any]:
        """The JSON result (docs/continuation.md): the parameter, its range, the points, the special points."""
        return {
            "parameter": self.parameter,
            "start": self.start,
            "stop": self.stop,
            "config": self.config_name,
            "model": self.model,
            "points": self.points,
            "special_points": [{k: v for k, v in vars(s).items() if v is not None} for s in self.special_points],
            "end": self.end,
            "cycles": self.cycles,
            "wall_time_s": self.wall_time,
        }

    def columns(self) -> dict[str, np.ndarray]:
        """The points' scalars as named columns (and ``d_<output>/d_<key>`` per point, if stored)."""
        keys = ("value", "mean_speed", "stable", "speed_min", "speed_max", "twist_max", "cyclic_irregularity", "max_multiplier")
        cols = {k: np.array([float(p[k]) for p in self.points]) for k in keys}
        if self.points and "sensitivity" in self.points[0]:  # d output / d key per point
            for output, derivs in self.points[0]["sensitivity"].items():
                for key in derivs:
                    cols[f"d_{output}/d_{key}"] = np.array([p["sensitivity"][output][key] for p in self.points])
        return cols

    def to_pandas(self):
        """The points as a ``pandas.DataFrame``, one row per point in branch order (:meth:`columns`)."""
        import pandas as pd

        return pd.DataFrame(self.columns())

    def save(self, json_path: str | Path, csv_path: str | Path | None = None) -> Path:
        """Write the JSON result and, if asked, the points as CSV (atomically).

        Parameters
        ----------
        json_path : str or Path
            The JSON result.
        csv_path : str or Path, optional
            Also write :meth:`columns` here.

        Returns
        -------
        Path
            The JSON written.
        """
        path = super().save(json_path)
        if csv_path is not None:
            write_csv(csv_path, self.columns())
        return path

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "Branch":
        return cls(
            parameter=data["parameter"], start=data["start"], stop=data["stop"], config_name=data.get("config", ""),
            model=data.get("model", ""), points=list(data["points"]),
            special_points=[SpecialPoint(**s) for s in data.get("special_points", [])],
            wall_time=_float(data.get("wall_time_s")), end=data.get("end", ""), cycles=int(data.get("cycles", 1)),
        )


@dataclass
class FoldCurve(Branch):
    """A fold (or, ``kind`` period_doubling / neimark_sacker, a period doubling / Neimark–Sacker
    point) of a one-parameter branch continued in a second parameter (docs/continuation.md, "Fold
    curves", "Period-doubling curves", "Neimark–Sacker curves"): every point such an orbit, with
    ``value`` (``parameter``), ``value2`` (``parameter2``), ``stable`` (the multipliers other
    than the +1 of the fold, the -1, or the pair on the unit circle),
    ``quadratic_coefficient`` (of the fold's normal form, scaled unknowns; it changes sign at a
    cusp; NaN on the other curves) and, on a Neimark–Sacker curve, ``angle`` (the pair's
    argument, [rad] in (0, pi)); ``start``, ``stop`` are the branch's range, ``start2``,
    ``stop2`` the second parameter's."""

    parameter2: str = ""
    start2: float = float("nan")
    stop2: float = float("nan")
    kind: str = "fold"  # or period_doubling / neimark_sacker: every point such an orbit

    def summary(self) -> dict[str, Any]:
        """The JSON result: as :meth:`Branch.summary`, with the second parameter, its range and the kind."""
        return {**super().summary(), "parameter2": self.parameter2, "start2": self.start2, "stop2": self.stop2,
                "kind": self.kind}

    def columns(self) -> dict[str, np.ndarray]:
        """The points' scalars as named columns, ``value2``, ``quadratic_coefficient`` and (Neimark–Sacker)
        ``angle`` too."""
        cols = super().columns()
        names = ("value2", "quadratic_coefficient") + (("angle",) if self.kind == "neimark_sacker" else ())
        return {"value": cols.pop("value"), **{k: np.array([float(p[k]) for p in self.points]) for k in names}, **cols}

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "FoldCurve":
        branch = Branch._from_json(data, npz)
        return cls(**vars(branch), parameter2=data["parameter2"], start2=data["start2"], stop2=data["stop2"],
                   kind=data.get("kind", "fold"))


@dataclass(frozen=True)
class Sensitivities(Result):
    """Derivatives of steady-state outputs w.r.t. parameters (docs/sensitivity.md).

    ``values`` {output: y}; ``derivatives`` {output: {dotted key: dy/dkey}} in SI units, for an
    increase of the parameter; ``left_derivatives`` {output: {key: dy/dkey for a decrease}} only
    where the two differ: a speed or twist extreme reached at several equal peaks (a healthy
    engine's symmetry) that the parameter separates, e.g. a misfire level from 0;
    ``parameters`` {dotted key: value} of the parameters differentiated.
    """

    values: dict[str, float]
    derivatives: dict[str, dict[str, float]]
    left_derivatives: dict[str, dict[str, float]]
    parameters: dict[str, float]
    converged: bool = True
    config_name: str = ""
    model: str = ""
    steady_time: float = float("nan")  # [s] steady solve (0 when an orbit was given)
    derivative_time: float = float("nan")  # [s] all derivatives after the steady solve

    def elasticities(self, output: str) -> dict[str, float | None]:
        """``key / y * dy/dkey`` (None where the output is 0).

        Parameters
        ----------
        output : str
            Name of an output, a key of ``values``.

        Returns
        -------
        dict
            ``{dotted key: elasticity}`` (dimensionless).
        """
        y = self.values[output]
        return {k: (self.parameters[k] * d / y if y != 0 else None) for k, d in self.derivatives.get(output, {}).items()}

    def ranked(self, output: str) -> list[tuple[str, float | None, float]]:
        """``(key, elasticity, derivative)`` by decreasing |elasticity| (then |derivative|).

        Parameters
        ----------
        output : str
            As for :meth:`elasticities`.

        Returns
        -------
        list of tuple
            ``(dotted key, elasticity, derivative [output unit / parameter unit])``.
        """
        elast = self.elasticities(output)
        rows = [(k, elast[k], d) for k, d in self.derivatives.get(output, {}).items()]
        return sorted(rows, key=lambda r: (-abs(r[1] or 0.0), -abs(r[2])))

    def summary(self) -> dict[str, Any]:
        """The JSON result (docs/sensitivity.md): ``{output: {value, derivatives, elasticities, converged[, left_derivatives]}}``."""
        out = {}
        for name, value in self.values.items():
            out[name] = {"value": value, "derivatives": dict(self.derivatives.get(name, {})),
                         "elasticities": self.elasticities(name) if name in self.derivatives else {},
                         "converged": self.converged}
            if self.left_derivatives.get(name):
                out[name]["left_derivatives"] = dict(self.left_derivatives[name])
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready full content: values, derivatives, elasticities, parameters and solver details."""
        return to_jsonable({
            "values": self.values, "derivatives": self.derivatives, "left_derivatives": self.left_derivatives,
            "elasticities": {name: self.elasticities(name) for name in self.derivatives},
            "parameters": self.parameters, "converged": self.converged, "config": self.config_name,
            "model": self.model, "steady_time_s": self.steady_time, "derivative_time_s": self.derivative_time,
        })

    def to_pandas(self):
        """One row per (output, parameter): the parameter's ``value``, ``derivative``, ``elasticity``
        and ``left_derivative`` (NaN where it equals the derivative), as a ``pandas.DataFrame``."""
        import pandas as pd

        rows = []
        for name, derivs in self.derivatives.items():
            elast, left = self.elasticities(name), self.left_derivatives.get(name, {})
            for key, d in derivs.items():
                rows.append({"output": name, "parameter": key, "value": self.parameters[key], "derivative": d,
                             "elasticity": np.nan if elast[key] is None else elast[key],
                             "left_derivative": left.get(key, np.nan)})
        columns = ["output", "parameter", "value", "derivative", "elasticity", "left_derivative"]
        return pd.DataFrame(rows, columns=columns).set_index(["output", "parameter"])

    def _arrays(self) -> dict[str, np.ndarray]:
        return {
            "parameter_names": np.array(list(self.parameters), dtype=str),
            "parameter_values": np.array(list(self.parameters.values()), dtype=float),
            "converged": np.array(self.converged), "config": np.array(self.config_name), "model": np.array(self.model),
            "steady_time": np.array(self.steady_time), "derivative_time": np.array(self.derivative_time),
        }

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "Sensitivities":
        with np.load(npz, allow_pickle=False) as z:
            parameters = dict(zip((str(k) for k in z["parameter_names"]), z["parameter_values"].tolist()))
            meta = {k: z[k].item() for k in ("converged", "config", "model", "steady_time", "derivative_time")}
        return cls(
            values={name: _float(entry["value"]) for name, entry in data.items()},
            derivatives={name: entry["derivatives"] for name, entry in data.items() if entry["derivatives"]},
            left_derivatives={name: entry["left_derivatives"] for name, entry in data.items() if "left_derivatives" in entry},
            parameters=parameters, converged=bool(meta["converged"]), config_name=str(meta["config"]),
            model=str(meta["model"]), steady_time=float(meta["steady_time"]), derivative_time=float(meta["derivative_time"]),
        )


@dataclass(frozen=True)
class MisfireEstimate(Result):
    """Misfire levels and load torque fitted to a speed trace (docs/identification.md).

    ``misfire`` one level per cylinder (0 healthy, 1 no combustion), ``misfire_ci95`` one
    ``[low, high]`` per cylinder (clipped to [0, 1]), ``load_torque`` beta0 [N m],
    ``residual_rms`` [rad/s], ``noise_std`` [rad/s] the noise level used, ``fitted`` the further
    parameters estimated (``identify --fit``) by dotted key, ``{"value": v, "ci95": [lo, hi]}`` [SI]
    (``None`` both where the trace cannot determine them), ``covariance`` of
    (m_1..m_N, beta0, fitted keys), ``location`` the wheel's (flywheel or crank); ``fit_*`` per
    interval of the cycle (end angle [deg]): the measured speed averaged over the cycles, the fit
    as the sensor shows it (with the fitted tooth errors) and the model's own speed.
    """

    misfire: list[float]
    misfire_ci95: list[list[float]]
    load_torque: float
    load_torque_ci95: list[float]
    covariance: list[list[float]]
    residual_rms: float
    noise_std: float
    converged: bool
    status: str
    iterations: int
    distinguishable: bool
    warnings: list[str]
    cycles: float
    rows: int
    config_name: str
    source: str
    fit_angle_deg: np.ndarray
    fit_measured: np.ndarray
    fit_predicted: np.ndarray
    fit_model: np.ndarray
    solve_time: float = float("nan")
    location: str = "flywheel"  # where the wheel sat: the flywheel or throw 1 (crank)
    fitted: dict[str, dict] = field(default_factory=dict)  # {key: {"value": v or None, "ci95": [lo, hi] or None}}
    fit_solution: Any = field(default=None, repr=False, compare=False)  # the converged NLP solution: a ``guess=`` for the next fit

    def summary(self) -> dict[str, Any]:
        """The JSON result (docs/identification.md): levels, intervals, load torque, fit quality."""
        names = ("converged", "misfire", "misfire_ci95", "load_torque", "load_torque_ci95", "fitted", "residual_rms",
                 "noise_std", "distinguishable", "warnings", "covariance", "status", "iterations", "cycles", "rows",
                 "location")
        return {**{name: getattr(self, name) for name in names}, "config": self.config_name, "trace": self.source,
                "solve_time_s": self.solve_time}

    def _fit(self) -> dict[str, np.ndarray]:
        return {"angle_deg": self.fit_angle_deg, "measured": self.fit_measured, "predicted": self.fit_predicted,
                "model": self.fit_model}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready full content: the summary and the fit per interval (``fit``: angle [deg], speeds [rad/s])."""
        return to_jsonable({**self.summary(), "fit": self._fit()})

    def to_pandas(self):
        """The fit per interval as a ``pandas.DataFrame`` indexed by the interval's end angle [deg]:
        ``measured``, ``predicted`` (as the sensor shows it) and ``model`` speeds [rad/s]."""
        import pandas as pd

        return pd.DataFrame(self._fit()).set_index("angle_deg")

    def _arrays(self) -> dict[str, np.ndarray]:
        return {f"fit_{k}": np.asarray(v) for k, v in self._fit().items()}

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "MisfireEstimate":
        with np.load(npz, allow_pickle=False) as z:
            fit = {k: z[f"fit_{k}"] for k in ("angle_deg", "measured", "predicted", "model")}
        return cls(
            misfire=data["misfire"], misfire_ci95=data["misfire_ci95"], load_torque=_float(data["load_torque"]),
            load_torque_ci95=data["load_torque_ci95"], covariance=data["covariance"],
            residual_rms=_float(data["residual_rms"]), noise_std=_float(data["noise_std"]),
            converged=bool(data["converged"]), status=data["status"], iterations=data["iterations"],
            distinguishable=bool(data["distinguishable"]), warnings=data["warnings"], cycles=data["cycles"],
            rows=data["rows"], config_name=data["config"], source=data["trace"],
            fit_angle_deg=fit["angle_deg"], fit_measured=fit["measured"], fit_predicted=fit["predicted"],
            fit_model=fit["model"], solve_time=_float(data["solve_time_s"]), fitted=data.get("fitted", {}),
            location=data.get("location", "flywheel"),
        )


@dataclass(frozen=True)
class CycleEstimate(Result):
    """Misfire cycle by cycle: the per-cycle transient fit of a speed trace (docs/identification.md).

    ``cycles``: one entry per complete cycle (from cylinder 1's firing TDC): ``index`` (the
    cycle's number, crank angle ``720 index`` deg), ``start_time_s`` (the trace's time of that
    TDC) and per cylinder ``imep_pa`` [Pa], ``imep_ci95``, ``misfire`` (``1 - imep / p_eff``),
    ``misfire_ci95`` (not clipped to [0, 1]: the levels are fitted without bounds) and
    ``misfired`` (the level's interval lies above 0.5).
    ``fitted``: ``{key: {"value", "ci95"}}`` (None where the data do not determine the key);
    ``load_torque`` beta0 [N m] (with ``load_model="step"`` the one before the step);
    ``load_step``: None, or ``{"time_s", "torque", "change"}``, each ``{"value", "ci95"}``: from
    ``time_s`` [s, the trace's clock] on the load torque is ``torque`` [N m], ``change`` above
    ``load_torque``; ``p_eff`` [Pa] the reference of the levels; ``fit_*`` per trace row after
    the first: its time [s], the measured speed, the fit as the sensor shows it and the model's
    mean speed over the row's interval [rad/s].
    """

    cycles: list[dict]
    fitted: dict[str, dict]
    load_torque: float
    load_torque_ci95: list[float]
    residual_rms: float
    noise_std: float
    converged: bool
    status: str
    iterations: int
    warnings: list[str]
    config_name: str
    source: str
    p_eff: float
    fit_time_s: np.ndarray
    fit_measured: np.ndarray
    fit_predicted: np.ndarray
    fit_model: np.ndarray
    solve_time: float = float("nan")
    load_model: str = "constant"
    load_step: dict | None = None

    def levels(self) -> np.ndarray:
        """The misfire levels, one row per cycle, one column per cylinder."""
        return np.array([c["misfire"] for c in self.cycles], dtype=float)

    def misfires(self) -> list[tuple[int, int]]:
        """``(cycle index, cylinder number)`` of every misfired cylinder."""
        return [(c["index"], j + 1) for c in self.cycles for j, flag in enumerate(c["misfired"]) if flag]

    def summary(self) -> dict[str, Any]:
        """The JSON result: ``cycles``, ``fitted``, ``load_torque``, ``residual_rms``, ``noise_std``,
        ``converged``, ``warnings`` and the fit's status."""
        names = ("converged", "cycles", "fitted", "load_torque", "load_torque_ci95", "load_model", "load_step", "p_eff",
                 "residual_rms", "noise_std", "warnings", "status", "iterations")
        return {**{name: getattr(self, name) for name in names}, "config": self.config_name, "trace": self.source,
                "solve_time_s": self.solve_time}

    def _fit(self) -> dict[str, np.ndarray]:
        return {"time_s": self.fit_time_s, "measured": self.fit_measured, "predicted": self.fit_predicted,
                "model": self.fit_model}

    def to_pandas(self):
        """The levels as a ``pandas.DataFrame``, one row per cycle and cylinder: ``cycle``, ``cylinder``,
        ``start_time_s``, ``imep_pa``, ``misfire``, their interval bounds and ``misfired``."""
        import pandas as pd

        rows = [{"cycle": c["index"], "cylinder": j + 1, "start_time_s": c["start_time_s"], "imep_pa": c["imep_pa"][j],
                 "imep_low": c["imep_ci95"][j][0], "imep_high": c["imep_ci95"][j][1], "misfire": c["misfire"][j],
                 "misfire_low": c["misfire_ci95"][j][0], "misfire_high": c["misfire_ci95"][j][1],
                 "misfired": c["misfired"][j]}
                for c in self.cycles for j in range(len(c["misfire"]))]
        return pd.DataFrame(rows)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {f"fit_{k}": np.asarray(v) for k, v in self._fit().items()}

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "CycleEstimate":
        with np.load(npz, allow_pickle=False) as z:
            fit = {k: z[f"fit_{k}"] for k in ("time_s", "measured", "predicted", "model")}
        return cls(
            cycles=data["cycles"], fitted=data["fitted"], load_torque=_float(data["load_torque"]),
            load_torque_ci95=data["load_torque_ci95"], residual_rms=_float(data["residual_rms"]),
            noise_std=_float(data["noise_std"]), converged=bool(data["converged"]), status=data["status"],
            iterations=data["iterations"], warnings=data["warnings"], config_name=data["config"], source=data["trace"],
            p_eff=_float(data["p_eff"]), fit_time_s=fit["time_s"], fit_measured=fit["measured"],
            fit_predicted=fit["predicted"], fit_model=fit["model"], solve_time=_float(data["solve_time_s"]),
            load_model=data.get("load_model", "constant"), load_step=data.get("load_step"),
        )


@dataclass(frozen=True)
class ModalResult(Result):
    """Natural frequencies and mode shapes of a flexible engine's torsional chain (docs/modes.md).

    The chain uses mean inertias and no damping. The rigid-body mode (0 Hz, uniform rotation)
    is *excluded* from ``natural_frequencies_hz`` and ``mode_shapes`` and reported apart as
    ``rigid_body_mode`` in the JSON.

    Attributes
    ----------
    natural_frequencies_hz
        Elastic natural frequencies [Hz], ascending, shape (N,) for N throws.
    mode_shapes
        One row per elastic mode, one column per coordinate (``coordinates``), scaled so that
        the largest-magnitude entry is +1; shape (N, N + 1).
    coordinates
        ``theta_1 .. theta_N, psi`` (throws from the free end, then the load).
    inertias, stiffnesses
        The chain [kg m^2], [N m/rad]: ``stiffnesses[i]`` joins coordinates i and i + 1.
    campbell_orders
        Engine orders of the Campbell diagram.
    campbell
        Crossings ``{"mode", "order", "frequency_hz", "speed_rad_s", "speed_rpm"}`` sorted by speed.
    """

    natural_frequencies_hz: np.ndarray
    mode_shapes: np.ndarray
    coordinates: tuple[str, ...]
    inertias: np.ndarray
    stiffnesses: np.ndarray
    campbell_orders: np.ndarray
    campbell: list[dict]
    config_name: str = ""

    def summary(self) -> dict[str, Any]:
        """The JSON result."""
        f = np.asarray(self.natural_frequencies_hz, dtype=float)
        return {
            "natural_frequencies_hz": f.tolist(),
            "natural_frequencies_rad_s": (2 * np.pi * f).tolist(),
            "mode_shapes": np.asarray(self.mode_shapes, dtype=float).tolist(),
            "coordinates": list(self.coordinates),
            "rigid_body_mode": {"frequency_hz": 0.0, "shape": [1.0] * len(self.coordinates),
                                "note": "excluded from natural_frequencies_hz and mode_shapes"},
            "inertias": np.asarray(self.inertias, dtype=float).tolist(),
            "stiffnesses": np.asarray(self.stiffnesses, dtype=float).tolist(),
            "campbell": {"orders": np.asarray(self.campbell_orders, dtype=float).tolist(), "crossings": self.campbell},
            "config": self.config_name,
        }

    def to_pandas(self):
        """The elastic modes as a ``pandas.DataFrame`` indexed by mode number (1..N):
        ``frequency_hz`` [Hz] and the shape's entry for every coordinate."""
        import pandas as pd

        table = pd.DataFrame(np.asarray(self.mode_shapes, dtype=float), columns=list(self.coordinates),
                             index=pd.RangeIndex(1, len(self.natural_frequencies_hz) + 1, name="mode"))
        table.insert(0, "frequency_hz", np.asarray(self.natural_frequencies_hz, dtype=float))
        return table

    @classmethod
    def _from_json(cls, data: dict[str, Any], npz: Path) -> "ModalResult":
        coordinates = tuple(data["coordinates"])
        return cls(
            natural_frequencies_hz=np.array(data["natural_frequencies_hz"], dtype=float),
            mode_shapes=np.array(data["mode_shapes"], dtype=float).reshape(-1, len(coordinates)),
            coordinates=coordinates,
            inertias=np.array(data["inertias"], dtype=float),
            stiffnesses=np.array(data["stiffnesses"], dtype=float),
            campbell_orders=np.array(data["campbell"]["orders"], dtype=float),
            campbell=data["campbell"]["crossings"],
            config_name=data.get("config", ""),
        )
