"""Checkpoints of a continuation run: the branch so far and what the next step starts from.

Beside the branch JSON, ``<name>.state.npz`` holds the last two points (scaled unknowns, mesh,
node values and parameter), the run's scaling and the next step, so that a resumed run
continues exactly as the uninterrupted one would. Each stored point is re-solved from its
:class:`~.orbit.WarmStart` (its orbit is not stored) and then restored exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.files import write_npz
from ..results import Branch
from . import periodic
from .branch_tracer import Point, Tracer
from .orbit import WarmStart


def state_path(path: str | Path) -> Path:
    """The NPZ file beside a branch checkpoint ``path``."""
    return Path(path).with_suffix(".state.npz")


def save_checkpoint(path: str | Path | None, branch: Branch, last: list[Point], tracer: Tracer, step: float) -> None:
    """Write the branch to ``path`` and the state of the run beside it (atomic; nothing without a path)."""
    if path is None:
        return
    path = Path(path)
    branch.save(path)
    if last:
        arrays = {"scale": tracer.scale, "offset": tracer.offset, "step": np.array(step)}
        for i, pt in enumerate(last[-2:]):
            arrays[f"w{i}"], arrays[f"u{i}"], arrays[f"mesh{i}"] = pt.w, np.array(pt.u), pt.mesh
            arrays[f"nodes{i}"] = np.asarray(pt.orbit.node_values)
        write_npz(state_path(path), arrays)


def load_checkpoint(path: str | Path, tracer: Tracer, ds: float) -> tuple[Branch, list[Point], float]:
    """The branch, its last points (re-solved) and the next step of a checkpoint written by
    :func:`save_checkpoint` for the same sweep; ``ds`` when the state holds no step."""
    path = Path(path)
    branch = Branch.load(path)
    if branch.parameter != tracer.key or branch.start != tracer.start or branch.stop != tracer.stop:
        raise InputError(f"resume: {path} holds a sweep of {branch.parameter} from {branch.start:g} to "
                         f"{branch.stop:g}, not of {tracer.key} from {tracer.start:g} to {tracer.stop:g}")
    state = state_path(path)
    points: list[Point] = []
    step = ds
    if not state.exists():
        return branch, points, step
    with np.load(state) as z:
        scaled = "scale" in z.files  # the run's scaling and step (the stored w are in that scaling)
        if scaled:
            tracer.scale, tracer.offset, step = z["scale"], z["offset"], float(z["step"])
        for i in range(2):
            if f"w{i}" not in z.files:
                continue
            u = float(z[f"u{i}"])
            start = WarmStart(mesh=z[f"mesh{i}"], node_values=z[f"nodes{i}"], degree=tracer.steady.colloc.degree)
            orbit = periodic.steady_state(tracer.model, parameters={tracer.key: tracer.value(u)}, guess=start,
                                          on_failure="ignore")
            if orbit.converged:
                point = tracer.point_from_orbit(orbit, u)
                if scaled:  # the point exactly as it was (its orbit re-solved)
                    point = Point(w=z[f"w{i}"], u=u, mesh=z[f"mesh{i}"], orbit=orbit, colloc=point.colloc)
                points.append(point)
    return branch, points, step
