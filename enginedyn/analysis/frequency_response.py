"""Frequency-response curves of the 2-DOF model near omega ~ 1 (paper Figs. 4, 6, 7).

Order-1 twist amplitude ``|theta - psi|`` against the detuning ``sigma = (Omega/omega0 - 1)/eps``,
curve numbers as in the paper's Fig. 4:

1. multiple scales with the mean-speed condition (19);
2. the nonlinear model (Eqs. 4, 5), a branch of periodic steady states in p_eff
   (:func:`enginedyn.continuation`);
3. the constant-coefficient model (``I_E = I0``) with (19);
4. multiple scales with (26).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Sequence

import numpy as np

from ..io.files import to_jsonable, write_json
from ..models.linearized import LinearizedModel
from ..results import Branch
from .multiple_scales import frequency_response

CURVE_LABELS = {
    1: "1: multiple scales, Eq. (19)",
    2: "2: nonlinear model",
    3: "3: constant coefficients",
    4: "4: multiple scales, Eq. (26)",
}


@dataclass(frozen=True)
class ResponseCurve:
    """One curve of a frequency-response diagram; arrays of equal length, in curve order.

    Attributes
    ----------
    number
        Curve number of the paper's Fig. 4 (1–4).
    sigma, p_eff, mean_speed, twist_amplitude
        Detuning, mean effective pressure [Pa], mean speed [rad/s], order-1 twist amplitude [rad].
    stable
        Stability of each point.
    segment
        Points with the same segment number are joined in a plot (e.g. the two roots of (26)).
    """

    number: int
    sigma: np.ndarray
    p_eff: np.ndarray
    mean_speed: np.ndarray
    twist_amplitude: np.ndarray
    stable: np.ndarray
    segment: np.ndarray

    @property
    def label(self) -> str:
        return CURVE_LABELS[self.number]

    def peak(self) -> dict[str, float]:
        """The point of largest twist amplitude: ``sigma``, ``p_eff``, ``twist_amplitude``."""
        k = int(np.argmax(self.twist_amplitude))
        return {"sigma": float(self.sigma[k]), "p_eff": float(self.p_eff[k]),
                "twist_amplitude": float(self.twist_amplitude[k])}

    def columns(self) -> dict[str, np.ndarray]:
        """Columns for CSV (``curve`` = the curve number)."""
        return {"curve": np.full(self.sigma.size, float(self.number)), "segment": self.segment, "sigma": self.sigma,
                "p_eff": self.p_eff, "mean_speed": self.mean_speed, "twist_amplitude": self.twist_amplitude,
                "stable": self.stable.astype(float)}

    def summary(self) -> dict:
        """The curve's number and label, its point count and its peak (:meth:`peak`)."""
        return {"curve": self.number, "label": self.label, "points": int(self.sigma.size),
                "peak": self.peak() if self.sigma.size else None}

    def to_dict(self) -> dict:
        """JSON-ready full content: the summary and every point's values (``stable`` as booleans)."""
        arrays = {"sigma": self.sigma, "p_eff": self.p_eff, "mean_speed": self.mean_speed,
                  "twist_amplitude": self.twist_amplitude, "stable": self.stable.astype(bool), "segment": self.segment}
        return to_jsonable({**self.summary(), **arrays})

    def to_pandas(self):
        """The points as a ``pandas.DataFrame`` (:meth:`columns`, ``stable`` as booleans), in curve order."""
        import pandas as pd

        return pd.DataFrame({**self.columns(), "stable": self.stable.astype(bool)})

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON (atomically).

        Parameters
        ----------
        path : str or Path
            The JSON file.

        Returns
        -------
        Path
            The JSON written.
        """
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> "ResponseCurve":
        """Read a curve written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The JSON file.

        Returns
        -------
        ResponseCurve
        """
        data = json.loads(Path(path).read_text())
        values = {k: np.array([np.nan if v is None else v for v in data[k]], dtype=float)
                  for k in ("sigma", "p_eff", "mean_speed", "twist_amplitude", "segment")}
        return cls(number=int(data["curve"]), stable=np.array(data["stable"], dtype=bool), **values)


def multiple_scales_curve(model: LinearizedModel, sigmas: Sequence[float], condition: Literal["19", "26"],
                          max_twist: float = 0.5) -> ResponseCurve:
    """Curve 1 (``condition="19"``) or 4 (``"26"``); solutions with twist above ``max_twist`` [rad] dropped.

    Under (26) the lower and upper roots of the quadratic in ``a^2`` are segments 0 and 1; the upper
    one needs a twist of order 1 rad and lies outside the linearization unless ``max_twist`` allows it.
    """
    rows = []
    by_sigma: dict[float, int] = {}
    for point in frequency_response(model, sigmas, condition):
        root = by_sigma.get(point.sigma, 0)
        by_sigma[point.sigma] = root + 1
        if point.twist_amplitude <= max_twist:
            rows.append((root, point.sigma, point.p_eff, point.mean_speed, point.twist_amplitude, point.stable))
    rows.sort(key=lambda r: (r[0], r[1]))
    return _curve(1 if condition == "19" else 4, rows)


def constant_coefficient_curve(model: LinearizedModel, sigmas: Sequence[float]) -> ResponseCurve:
    """Curve 3: the constant-coefficient linear model (``I_E = I0``), mean speed by (19); always stable."""
    rows = []
    for sigma in sigmas:
        omega = model.omega0 * (1.0 + model.epsilon * sigma)
        p_eff = model.p_eff_rigid(omega)
        if p_eff >= 0.0:
            rows.append((0, float(sigma), p_eff, omega, model.constant_coefficient_twist(omega, p_eff), True))
    return _curve(3, rows)


def nonlinear_curve(model: LinearizedModel, branch: Branch) -> ResponseCurve:
    """Curve 2 from a branch of the nonlinear 2-DOF model in p_eff (``twist_order_1`` of its points)."""
    if branch.parameter != "operating_point.mean_effective_pressure":
        raise ValueError(f"nonlinear_curve: needs a branch in operating_point.mean_effective_pressure, got {branch.parameter}")
    rows = [(0, (p["mean_speed"] / model.omega0 - 1.0) / model.epsilon, p["value"], p["mean_speed"],
             p["twist_order_1"], p["stable"]) for p in branch.points]
    return _curve(2, rows)


def _curve(number: int, rows: list[tuple]) -> ResponseCurve:
    data = np.array([r[:5] for r in rows], dtype=float).reshape(-1, 5)
    return ResponseCurve(number=number, segment=data[:, 0], sigma=data[:, 1], p_eff=data[:, 2], mean_speed=data[:, 3],
                         twist_amplitude=data[:, 4], stable=np.array([bool(r[5]) for r in rows], dtype=bool))
