"""Edges of a sampled sensor channel: hysteresis thresholds that follow the amplitude, sub-sample timing.

A variable-reluctance (VR) sensor gives a voltage proportional to speed, so its amplitude can
change tenfold within a recording; a Hall sensor gives a square wave. Both are handled alike:
the local envelope (running maximum and minimum over a few of the slowest tooth periods) sets a
centre level and a band of ``hysteresis`` times the half amplitude around it. An edge is armed
when the signal leaves the band on one side and fires when it leaves it on the other; its time
is the crossing of the centre level just before, interpolated linearly between the two samples.
The centre of a VR signal is then refined to its mean over whole tooth periods (its DC offset).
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


def _block_envelope(x: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Running max and min over three blocks of ``block`` samples, interpolated to every sample."""
    n = x.size
    nb = -(-n // block)
    pad = nb * block - n
    xp = np.concatenate([x, np.full(pad, x[-1])]) if pad else x
    blocks = xp.reshape(nb, block)
    bmax, bmin = blocks.max(axis=1), blocks.min(axis=1)
    if nb > 2:
        bmax = np.maximum(np.maximum(np.r_[bmax[0], bmax[:-1]], bmax), np.r_[bmax[1:], bmax[-1]])
        bmin = np.minimum(np.minimum(np.r_[bmin[0], bmin[:-1]], bmin), np.r_[bmin[1:], bmin[-1]])
    centres = (np.arange(nb) + 0.5) * block
    index = np.arange(n, dtype=np.float64)
    return np.interp(index, centres, bmax), np.interp(index, centres, bmin)


def _vr_centre(x: np.ndarray, fire: np.ndarray, intervals: int = 5) -> np.ndarray:
    """A VR signal's centre level at every sample: its mean over ``intervals`` whole tooth
    periods (trigger to trigger) around it. Over a whole period the speed-weighted flux
    derivative integrates to zero, leaving the DC offset; the mid-point of the extremes does
    not, when the amplitude changes with the speed."""
    cs = np.concatenate([[0.0], np.cumsum(x)])
    k = min(intervals, fire.size - 1)
    mean = (cs[fire[k:]] - cs[fire[:-k]]) / (fire[k:] - fire[:-k])  # window j: triggers j .. j + k
    # interval i (trigger i to i + 1) takes the window centred on it
    j = np.clip(np.arange(fire.size - 1) - k // 2, 0, mean.size - 1)
    per_interval = mean[j]
    centre = np.empty(x.size)
    centre[: fire[0]] = per_interval[0]
    centre[fire[0]: fire[-1]] = np.repeat(per_interval, np.diff(fire))
    centre[fire[-1]:] = per_interval[-1]
    return centre


def is_two_level(x: np.ndarray) -> bool:
    """A square wave (Hall, digital) rather than a continuous waveform (VR): few samples mid-range."""
    top, bottom = float(x.max()), float(x.min())
    span = top - bottom
    return bool(np.mean((x > bottom + 0.2 * span) & (x < top - 0.2 * span)) <= 0.2)


def _triggers(x: np.ndarray, hi, lo, rising: bool) -> np.ndarray:
    """Indices where the hysteresis state flips to the firing side (first sample beyond it)."""
    state = np.zeros(x.size, dtype=np.int8)
    state[x > hi] = 1
    state[x < lo] = -1
    last = np.where(state != 0, np.arange(x.size), 0)
    np.maximum.accumulate(last, out=last)
    filled = state[last]
    fire, arm = (1, -1) if rising else (-1, 1)
    return np.flatnonzero((filled[1:] == fire) & (filled[:-1] == arm)) + 1


def check_channel(x: np.ndarray, name: str, time: np.ndarray) -> None:
    """InputError for a flat or clipped channel (a waveform with flat tops at its exact extremes)."""
    if x.size < 2 or not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.isfinite(x))[0]) if x.size else 0
        raise InputError(f"channel {name}: not a finite number at row {bad + 1}")
    top, bottom = float(x.max()), float(x.min())
    if top - bottom <= 1e-12 * max(1.0, abs(top), abs(bottom)):
        raise InputError(f"channel {name}: flat (every sample {top:g}); no sensor signal")
    if not is_two_level(x):  # a continuous waveform (a VR signal), not a two-level square wave
        for value, side in ((top, "maximum"), (bottom, "minimum")):
            at = x == value
            share = float(np.mean(at))
            if share > CLIP_SHARE:
                first = int(np.argmax(at))
                raise InputError(f"channel {name}: clipped: {share:.1%} of the samples sit at the {side} {value:g} "
                                 f"(first at t = {time[first]:.6g} s, row {first + 1}); widen the DAQ range")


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
    rising = edge == "rising"
    # the slowest tooth period (in samples), from a first pass with fixed thresholds
    sub = x[:: max(1, x.size // 200_000)]
    p_lo, p_hi = np.percentile(sub, [0.5, 99.5])
    mid, half = (p_hi + p_lo) / 2, (p_hi - p_lo) / 2
    first = _triggers(x, mid + 0.05 * half, mid - 0.05 * half, rising)
    if first.size < MIN_EDGES:
        raise InputError(f"channel {name}: {first.size} edges in {x.size} samples; no tooth signal found")
    period = float(np.percentile(np.diff(first), 98))
    block = int(min(max(4, 1.5 * period), max(4, x.size // 3)))
    top, bottom = _block_envelope(x, block)
    centre = 0.5 * (top + bottom)
    band = hysteresis * 0.5 * (top - bottom)
    fire = _triggers(x, centre + band, centre - band, rising)
    if fire.size < MIN_EDGES:
        raise InputError(f"channel {name}: {fire.size} edges in {x.size} samples; no tooth signal found")
    if not is_two_level(sub):
        centre = _vr_centre(x, fire)
    # the centre crossing before each trigger: the last sample on the armed side of the centre
    armed_side = (x <= centre) if rising else (x >= centre)
    last = np.where(armed_side, np.arange(x.size), -1)
    np.maximum.accumulate(last, out=last)
    k = last[fire - 1]
    ok = k >= 0
    k, fire = k[ok], fire[ok]
    x0, x1, c = x[k], x[k + 1], centre[k]
    frac = np.clip((c - x0) / (x1 - x0), 0.0, 1.0)
    times = time[k] + frac * (time[k + 1] - time[k])
    return AnalogEdges(times=times, amplitude=0.5 * (top - bottom)[fire])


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
