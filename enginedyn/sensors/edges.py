"""Edges of a sampled sensor channel: hysteresis thresholds that follow the amplitude, sub-sample timing.

A variable-reluctance (VR) sensor gives a voltage proportional to speed, so its amplitude can
change tenfold within a recording; a Hall sensor gives a square wave. Both are handled alike:
the local envelope (running maximum and minimum over a few of the slowest tooth periods) sets a
centre level and a band of ``hysteresis`` times the half amplitude around it. An edge is armed
when the signal leaves the band on one side and fires when it leaves it on the other; its time
is the crossing of the centre level just before, interpolated linearly between the two samples.
The centre of a VR signal is its mean over whole tooth periods (its DC offset; the median of
seven periods' means): the mid-point of the extremes is off when the amplitude changes with the
speed.
Everything is vectorised (no Python loop over samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

HYSTERESIS = 0.25  # band half-width as a share of the local half amplitude
CLIP_SHARE = 0.002  # this share of samples at exactly the extreme value (of a continuous waveform): clipped
MIN_EDGES = 8


@dataclass(frozen=True)
class AnalogEdges:
    """Edge times [s] of a channel and the local half amplitude at each [channel units]."""

    times: np.ndarray
    amplitude: np.ndarray


def _per_block(x: np.ndarray, block: int, values: np.ndarray, op) -> np.ndarray:
    """``op(x, values of its block)`` for every sample (block-wise broadcast, no per-sample copy of ``values``)."""
    n = x.size
    m = (n // block) * block
    out = np.empty(n, dtype=bool)
    if m:
        out[:m] = op(x[:m].reshape(-1, block), values[: m // block, None]).ravel()
    if m < n:
        out[m:] = op(x[m:], values[-1])
    return out


def _block_envelope(x: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Maximum and minimum of every block of ``block`` samples and its two neighbours."""
    n = x.size
    m = (n // block) * block
    parts = [x[:m].reshape(-1, block)] if m else []
    bmax = np.concatenate([p.max(axis=1) for p in parts] + ([np.array([x[m:].max()])] if m < n else []))
    bmin = np.concatenate([p.min(axis=1) for p in parts] + ([np.array([x[m:].min()])] if m < n else []))
    if bmax.size > 2:
        bmax = np.maximum(np.maximum(np.r_[bmax[0], bmax[:-1]], bmax), np.r_[bmax[1:], bmax[-1]])
        bmin = np.minimum(np.minimum(np.r_[bmin[0], bmin[:-1]], bmin), np.r_[bmin[1:], bmin[-1]])
    return bmax, bmin


def _triggers(up: np.ndarray, low: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hysteresis from the zone masks (above the band, below it): the first sample above the band
    of every rise that came from below it, and the last sample below the band before it."""
    d = np.diff(up.view(np.int8))
    enter = np.flatnonzero(d == 1) + 1
    d = np.diff(low.view(np.int8))
    leave = np.flatnonzero(d == -1)
    index = np.concatenate([leave, enter])
    label = np.concatenate([np.zeros(leave.size, np.int8), np.ones(enter.size, np.int8)])
    order = np.argsort(index, kind="stable")
    index, label = index[order], label[order]
    fire = np.flatnonzero((label[1:] == 1) & (label[:-1] == 0)) + 1
    return index[fire], index[fire - 1]


def _period(x: np.ndarray, chunks: int = 8, length: int = 1 << 17) -> float:
    """The slowest tooth period [samples] (98th percentile of the trigger spacing), from a pass with
    fixed thresholds on a few chunks spread over the recording."""
    sub = x[:: max(1, x.size // 200_000)]
    p_lo, p_hi = np.percentile(sub, [0.5, 99.5])
    mid, half = (p_hi + p_lo) / 2, (p_hi - p_lo) / 2
    if x.size <= chunks * length:
        pieces = [x]
    else:
        starts = np.linspace(0, x.size - length, chunks).astype(int)
        pieces = [x[a:a + length] for a in starts]
    spacing = [np.diff(_triggers(p > mid + 0.05 * half, p < mid - 0.05 * half)[0]) for p in pieces]
    spacing = np.concatenate(spacing)
    return float(np.percentile(spacing, 98)) if spacing.size >= MIN_EDGES else float("nan")


def _crossings(x: np.ndarray, fire: np.ndarray, armed: np.ndarray, level: np.ndarray) -> np.ndarray:
    """Sub-sample index of the last upward crossing of ``level`` (one per trigger) between the
    armed sample and the trigger, linear between samples."""
    span = fire - armed
    width = int(min(span.max(), max(8, np.percentile(span, 99))))
    back = fire[:, None] - 1 - np.arange(width)[None, :]  # fire - 1, fire - 2, ...
    valid = back >= armed[:, None]
    below = (x[np.maximum(back, 0)] <= level[:, None]) & valid
    found = below.any(axis=1)
    k = fire - 1 - np.argmax(below, axis=1)
    for i in np.flatnonzero(~found):  # a rise longer than the window (rare): searched one by one
        below_level = np.flatnonzero(x[armed[i]:fire[i]] <= level[i])
        k[i] = armed[i] + (int(below_level[-1]) if below_level.size else 0)
    x0, x1 = x[k], x[k + 1]
    return k + np.clip((level - x0) / (x1 - x0), 0.0, 1.0)


def is_two_level(x: np.ndarray) -> bool:
    """A square wave (Hall, digital) rather than a continuous waveform (VR): few samples mid-range."""
    top, bottom = float(x.max()), float(x.min())
    span = top - bottom
    return bool(np.mean((x > bottom + 0.2 * span) & (x < top - 0.2 * span)) <= 0.2)


def check_channel(x: np.ndarray, name: str, time: np.ndarray) -> None:
    """InputError for a flat or clipped channel (a waveform with flat tops at its exact extremes)."""
    if x.size < 2 or not np.isfinite(x.sum()):
        bad = int(np.flatnonzero(~np.isfinite(x))[0]) if x.size else 0
        if np.isinf(x[bad]):
            raise InputError(f"channel {name}: clipped: over-range marker at data row {bad + 1} (t = {time[bad]:.6g} s); "
                             "widen the DAQ range")
        raise InputError(f"channel {name}: not a finite number at data row {bad + 1}")
    top, bottom = float(x.max()), float(x.min())
    if top - bottom <= 1e-12 * max(1.0, abs(top), abs(bottom)):
        raise InputError(f"channel {name}: flat (every sample {top:g}); no sensor signal")
    if not is_two_level(x[:: max(1, x.size // 200_000)]):  # a continuous waveform (VR), not a square wave
        for value, side in ((top, "maximum"), (bottom, "minimum")):
            count = np.count_nonzero(x == value)
            if count > CLIP_SHARE * x.size:
                first = int(np.argmax(x == value))
                raise InputError(f"channel {name}: clipped: {count / x.size:.1%} of the samples sit at the {side} "
                                 f"{value:g} (first at t = {time[first]:.6g} s, data row {first + 1}); widen the DAQ range")


def analog_edges(time: np.ndarray, x: np.ndarray, *, edge: str = "rising", hysteresis: float = HYSTERESIS,
                 name: str = "signal") -> AnalogEdges:
    """Edge times [s] of a sampled VR or Hall channel ``x`` at ``time`` [s].

    ``edge``: the crossing of the centre level that marks a tooth, ``rising`` or ``falling``
    (for a VR sensor the one at the tooth's centre). InputError for a flat or clipped channel or
    one with too few edges.
    """
    x = np.asarray(x, dtype=np.float64)
    time = np.asarray(time, dtype=np.float64)
    if edge not in ("rising", "falling"):
        raise InputError(f"edge: expected rising or falling, got {edge!r}")
    if not 0 < hysteresis < 1:
        raise InputError(f"hysteresis: expected a share in (0, 1), got {hysteresis}")
    check_channel(x, name, time)
    if edge == "falling":
        x = -x
    period = _period(x)
    if not np.isfinite(period):
        raise InputError(f"channel {name}: fewer than {MIN_EDGES} edges in {x.size} samples; no tooth signal found")
    block = int(min(max(4, 2 * period), max(4, x.size // 3)))
    top, bottom = _block_envelope(x, block)
    centre = 0.5 * (top + bottom)
    band = hysteresis * 0.5 * (top - bottom)
    fire, armed = _triggers(_per_block(x, block, centre + band, np.greater),
                            _per_block(x, block, centre - band, np.less))
    if fire.size < MIN_EDGES:
        raise InputError(f"channel {name}: {fire.size} edges in {x.size} samples; no tooth signal found")
    b = np.minimum(fire // block, centre.size - 1)
    if is_two_level(x[:: max(1, x.size // 200_000)]):
        level = centre[b]
    else:  # a VR signal: its mean over whole tooth periods (trigger to trigger) around the edge, its
        # DC offset; the median of seven such means, so that a glitch's split period does not count
        cs = np.concatenate([[0.0], np.cumsum(x)])
        means = (cs[fire[1:]] - cs[fire[:-1]]) / np.diff(fire)
        w = min(7, means.size if means.size % 2 else means.size - 1)
        padded = np.pad(means, (w // 2, w // 2 + 1), mode="edge")
        level = np.median(np.lib.stride_tricks.sliding_window_view(padded, w), axis=1)[: fire.size]
    position = _crossings(x, fire, armed, level)
    i = np.floor(position).astype(np.int64)
    times = time[i] + (position - i) * (time[np.minimum(i + 1, time.size - 1)] - time[i])
    return AnalogEdges(times=times, amplitude=0.5 * (top - bottom)[b])


def digital_edges(time: np.ndarray, level: np.ndarray, *, edge: str = "rising", name: str = "signal") -> np.ndarray:
    """Transition times [s] of a two-level channel (a logic analyser's rows): the time of the
    first row at the new level."""
    level = np.asarray(level, dtype=np.float64)
    if edge not in ("rising", "falling"):
        raise InputError(f"edge: expected rising or falling, got {edge!r}")
    top, bottom = level.max(), level.min()
    if top == bottom:
        raise InputError(f"channel {name}: flat (every row {top:g}); no transitions")
    high = level > (top + bottom) / 2
    change = np.flatnonzero(high[1:] != high[:-1]) + 1
    want = high[change] if edge == "rising" else ~high[change]
    return np.asarray(time, dtype=np.float64)[change[want]]
