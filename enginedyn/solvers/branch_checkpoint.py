"""Checkpoints of a continuation run: the branch so far and what the next step starts from.

Beside the branch JSON, ``<name>.state.npz`` holds the last two points (scaled unknowns, mesh,
node values and parameter), the run's scaling, mesh size and next step, so that a resumed run
continues exactly as the uninterrupted one would, and the engine's parameters, by which a
checkpoint of another engine is recognized. Each stored point is re-solved from its
:class:`~.orbit.WarmStart` (its orbit is not stored) and then restored exactly.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.files import reading, write_npz
from ..results import Branch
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
        arrays = {"scale": tracer.scale, "offset": tracer.offset, "step": np.array(step), "p_base": tracer.p_base,
                  "parameter_names": np.array(tracer.model.parameter_names), "intervals": np.array(tracer.intervals)}
        for i, pt in enumerate(last[-2:]):
            arrays[f"w{i}"], arrays[f"u{i}"], arrays[f"mesh{i}"] = pt.w, np.array(pt.u), pt.mesh
            arrays[f"nodes{i}"] = np.asarray(pt.orbit.node_values)
        write_npz(state_path(path), arrays)


class CheckpointWarning(UserWarning):
    """A sweep asked to resume starts afresh: its checkpoint cannot be read."""


def load_checkpoint(path: str | Path, tracer: Tracer, ds: float) -> tuple[Branch, list[Point], float] | None:
    """The branch, its last points (re-solved) and the next step of a checkpoint written by
    :func:`save_checkpoint` for the same sweep; ``ds`` when the state holds no step.

    A checkpoint that cannot be read (truncated, its state file missing, or not a checkpoint at
    all) gives a :class:`CheckpointWarning` and ``None``: the sweep starts afresh. The checkpoint
    of another sweep, or of the same sweep of another engine, is an :class:`InputError`.
    """
    path = Path(path)
    state = state_path(path)
    try:
        branch = Branch.load(path)
        with reading(state, "checkpoint state"), np.load(state, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except InputError as exc:
        warnings.warn(f"resume: {exc}; the sweep starts afresh", CheckpointWarning, stacklevel=3)
        return None
    if branch.parameter != tracer.key or branch.start != tracer.start or branch.stop != tracer.stop:
        raise InputError(f"resume: {path} holds a sweep of {branch.parameter} from {branch.start:g} to "
                         f"{branch.stop:g}, not of {tracer.key} from {tracer.start:g} to {tracer.stop:g}")
    _check_same_engine(path, arrays, tracer)
    points: list[Point] = []
    step = ds
    scaled = "scale" in arrays  # the run's scaling and step (the stored w are in that scaling)
    if scaled:
        tracer.scale, tracer.offset, step = arrays["scale"], arrays["offset"], float(arrays["step"])
    if "intervals" in arrays:  # the mesh size the run had reached (error control changes it)
        tracer.set_intervals(int(arrays["intervals"]))
    for i in range(2):
        if f"w{i}" not in arrays:
            continue
        u = float(arrays[f"u{i}"])
        start = WarmStart(mesh=arrays[f"mesh{i}"], node_values=arrays[f"nodes{i}"], degree=tracer.steady.colloc.degree)
        if start.node_values.shape[-1] != tracer.steady.colloc.ny:
            raise InputError(f"resume: {path} is the checkpoint of another engine (other orbit states)")
        orbit = tracer.steady_at(tracer.value(u), start)
        if orbit.converged:
            point = tracer.point_from_orbit(orbit, u)
            if scaled:  # the point exactly as it was (its orbit re-solved)
                point = Point(w=arrays[f"w{i}"], u=u, mesh=arrays[f"mesh{i}"], orbit=orbit, colloc=point.colloc)
            points.append(point)
    return branch, points, step


def _check_same_engine(path: Path, arrays: dict[str, np.ndarray], tracer: Tracer) -> None:
    """An InputError naming the first parameter in which the checkpoint's engine differs."""
    names = list(tracer.model.parameter_names)
    stored = [str(n) for n in arrays.get("parameter_names", [])]
    if stored != names:
        raise InputError(f"resume: {path} is the checkpoint of another engine (other parameters: "
                         f"{len(stored)} against {len(names)})")
    values = np.asarray(arrays["p_base"], dtype=float)
    differ = np.flatnonzero(values != tracer.p_base)
    if differ.size:
        k = int(differ[0])
        raise InputError(f"resume: {path} is the checkpoint of another engine ({names[k]} = {values[k]:g} there, "
                         f"{tracer.p_base[k]:g} here); run without --resume to start again")
