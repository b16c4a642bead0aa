"""Result objects of the analyses; save/load JSON + NPZ + CSV. No CasADi here."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .io.files import write_csv, write_json, write_npz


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
    summary
        Scalar results (SPEC §8 ``simulate`` keys ``t``, ``mean_speed``, ...).
    """

    t: np.ndarray
    states: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)
    reference: str = "theta"  # angle of the load/flywheel coordinate: "theta" (rigid) or "psi"

    @property
    def mean_speed(self) -> float | None:
        """Mean speed of the load/flywheel over the last 720 deg cycle [rad/s]."""
        return self.summary.get("mean_speed")

    def columns(self) -> dict[str, np.ndarray]:
        """Every history as a named column, time first."""
        cols = {"time_s": self.t, "crank_angle_deg": np.degrees(self.states[self.reference])}
        cols.update(self.states)
        cols.update({k: v for k, v in self.outputs.items() if k not in cols})
        return cols

    def to_pandas(self):
        """Histories as a ``pandas.DataFrame`` indexed by time [s]."""
        import pandas as pd

        return pd.DataFrame(self.columns()).set_index("time_s")

    def save(self, directory: str | Path, json_path: str | Path | None = None) -> dict[str, Path]:
        """Write ``histories.csv``, ``histories.npz`` and ``summary.json`` (atomically)."""
        directory = Path(directory)
        csv = write_csv(directory / "histories.csv", self.columns())
        npz = write_npz(directory / "histories.npz", self.columns())
        summary = {**self.summary, "histories": {"csv": str(csv), "npz": str(npz)}}
        out = write_json(json_path or directory / "summary.json", summary)
        return {"csv": csv, "npz": npz, "json": out}
