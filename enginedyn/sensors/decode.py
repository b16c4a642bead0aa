"""Edge times of a crank wheel -> a speed trace (docs/decode.md): gaps, tooth indexing, repair, phase.

Every edge interval is divided by the local tooth period (the median of it and the two
intervals each side) and rounded: the number of tooth positions it spans (1 for neighbouring teeth, 3 across a
60-2 gap, 2 where an edge is missing). This ratio of successive tooth periods does not care
whether the engine speeds up or slows down. Counting positions through the recording gives
every edge a position; the wheel's pattern of present positions is then placed on them where it
fits best, which names every tooth. Edges much closer than the tooth period (contact bounce,
glitches) are rejected first; an edge that splits one interval into two fractional ones is an
extra edge and removed; an edge missing where the wheel has a tooth is inserted (its time
interpolated in angle, by the cubic through the two edges before and after); a revolution with more than ``max_repairs`` of these is dropped (the
trace keeps the longest run of good revolutions). A cam edge per cycle tells which revolution
holds cylinder 1's firing; without one the trace is marked phase-unknown.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ..errors import InputError
from ..io.traces import Trace, validate_trace
from .edges import HYSTERESIS, analog_edges, digital_edges
from .raw_io import RawRecording, check_time, read_raw
from .wheel import CrankWheel

GLITCH = 0.3  # an edge closer than this share of the local tooth period to the previous one is rejected
OFF_GRID = 0.2  # an interval this far off a whole number of positions is suspect
UNRECONCILED = 0.35  # ... and this far off, after repair, drops its revolution
MIN_REVOLUTIONS = 2
FIT_SHARE = 0.9  # the wheel's pattern must match this share of the positions covered
WINDOW = 5  # intervals in the local tooth period: the interval and two each side (robust to acceleration)
GLITCH_WINDOW = 9  # ... when rejecting glitches (a bounce burst makes several short intervals)
MIN_SPEED, MAX_SPEED = 0.3, 3000.0  # rad/s: a mean speed outside is a time column not in seconds


@dataclass(frozen=True)
class Decoded:
    """A decoded trace, its diagnostics (JSON-ready) and the events for the plot (times [s])."""

    trace: Trace
    diagnostics: dict
    edge_times: np.ndarray  # every edge of the trace (found or inserted) [s]
    rejected: np.ndarray = field(default_factory=lambda: np.empty(0))
    removed: np.ndarray = field(default_factory=lambda: np.empty(0))
    inserted: np.ndarray = field(default_factory=lambda: np.empty(0))
    dropped: list = field(default_factory=list)  # [(start, end)] of dropped revolutions [s]

    def save(self, path: str | Path) -> Path:
        """Write the trace (CSV, or MDF4 for ``.mf4``), atomically; returns the path."""
        return self.trace.save(path)

    def summary(self) -> dict:
        """The diagnostics."""
        return self.diagnostics


def _local_period(dt: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Median of the ``window`` intervals centred on each interval."""
    w = min(window, dt.size if dt.size % 2 else dt.size - 1)
    if w < 3:
        return np.full(dt.size, np.median(dt))
    half = w // 2
    return np.median(sliding_window_view(np.pad(dt, half, mode="edge"), w), axis=1)


def _reject_glitches(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(kept, rejected) edge times: an edge closer than GLITCH local periods to its predecessor goes."""
    if t.size < 3:
        return t, np.empty(0)
    dt = np.diff(t)
    bad = np.concatenate([[False], dt < GLITCH * _local_period(dt, GLITCH_WINDOW)])
    return t[~bad], t[bad]


def _remove_extras(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove edges that split a whole number of positions into two fractional intervals."""
    removed = []
    for _ in range(3):
        dt = np.diff(t)
        u = dt / _local_period(dt)
        dev = np.abs(u - np.round(u))
        pair = u[:-1] + u[1:]
        cand = np.flatnonzero(((dev[:-1] > OFF_GRID) & (dev[1:] > OFF_GRID) | (np.minimum(u[:-1], u[1:]) < 0.5))
                              & (np.abs(pair - np.round(pair)) < OFF_GRID) & (np.round(pair) >= 1)) + 1
        if cand.size == 0:
            break
        cand = cand[np.concatenate([[True], np.diff(cand) > 1])]  # not two neighbours at once
        removed.append(t[cand])
        t = np.delete(t, cand)
    return t, np.concatenate(removed) if removed else np.empty(0)


def _positions(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position of every edge (cumulative whole positions), the intervals' spans and their deviation."""
    dt = np.diff(t)
    u = dt / _local_period(dt)
    k = np.maximum(np.round(u), 1).astype(np.int64)
    return np.concatenate([[0], np.cumsum(k)]), k, np.abs(u - k)


def detect_wheel(pos: np.ndarray, k: np.ndarray, t: np.ndarray) -> CrankWheel:
    """The wheel N-M[-M...] of a recording: N from the recurrence of the widest gap, its teeth
    the positions seen in most revolutions. InputError if no gap recurs."""
    for v in sorted({int(x) for x in k[k >= 2]}, reverse=True):
        starts = pos[:-1][k >= v]
        if starts.size < 2:
            continue
        spacing = np.diff(starts)
        values, counts = np.unique(spacing, return_counts=True)
        n = int(values[np.argmax(counts)])
        if n >= 4 and np.mean(spacing % n == 0) >= 0.9:
            residues = (pos - (starts[0] + k[k >= v][0])) % n
            h = np.bincount(residues, minlength=n)
            span = np.arange(pos[0], pos[-1] + 1)
            c = np.bincount((span - (starts[0] + k[k >= v][0])) % n, minlength=n)
            present = np.flatnonzero(h >= 0.5 * c)
            if present.size >= 3 and present.size < n:
                return CrankWheel.from_present(n, present)
    ratio = float(np.max(np.diff(t)) / np.median(np.diff(t))) if t.size > 2 else 0.0
    raise InputError(f"no gap found: no tooth period that recurs at least twice {ratio:.2g}x wider than its "
                     f"neighbours in {t.size} edges (t = {t[0]:.6g} to {t[-1]:.6g} s); is it a missing-tooth wheel?")


def _orientation(pos: np.ndarray, wheel: CrankWheel) -> tuple[int, float]:
    """The residue of tooth 0 among the positions, and how well the pattern fits (the smaller of the
    shares of its gap positions found empty and of its teeth found).

    Ties (a tooth missing in every revolution next to a gap) go to the placement that has the
    missing tooth right after the gap (tooth 0)."""
    n = wheel.positions
    h = np.bincount(pos % n, minlength=n).astype(float)
    c = np.bincount(np.arange(pos[0], pos[-1] + 1) % n, minlength=n).astype(float)
    mask = wheel.mask.astype(float)
    shifts = (np.arange(n)[:, None] + np.arange(n)[None, :]) % n  # [o, j]: residue of position j of the wheel
    expect = np.zeros((n, n))
    expect[np.arange(n)[:, None], shifts] = mask[None, :]  # expect[o, residue]
    score = expect @ h + (1 - expect) @ (c - h)
    best = np.flatnonzero(score >= score.max() - 1e-9)
    if best.size > 1:
        order = np.cumsum(mask) - 1  # tooth index of each wheel position
        penalty = [np.sum((c - h)[shifts[o]] * mask * order) for o in best]
        best = best[[int(np.argmin(penalty))]]
    o = int(best[0])
    # the share of the wheel's gap positions that are empty, and of its teeth that are seen
    absent = (1 - expect[o]) @ (c - h) / max((1 - expect[o]) @ c, 1.0)
    present = expect[o] @ h / max(expect[o] @ c, 1.0)
    return o, float(min(absent, present))


def _interpolate_time(a: np.ndarray, angles: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Time [s] at the angles ``a`` [deg]: the cubic through the two known edges before and the
    two after (Lagrange; it follows the speed's change across a gap in a run-up)."""
    if a.size == 0 or angles.size < 4:
        return np.interp(a, angles, times)
    j = np.clip(np.searchsorted(angles, a), 2, angles.size - 2)
    idx = j[:, None] + np.arange(-2, 2)[None, :]
    xa, ya = angles[idx], times[idx]
    out = np.zeros(a.size)
    for m in range(4):
        term = ya[:, m].copy()
        for q in range(4):
            if q != m:
                term *= (a - xa[:, q]) / (xa[:, m] - xa[:, q])
        out += term
    return out


def _circular(a: np.ndarray) -> np.ndarray:
    """Distance [deg] of angles from 0 modulo 720, in [0, 360]."""
    return np.abs((a + 360.0) % 720.0 - 360.0)


def decode_edges(times, wheel: str | CrankWheel = "60-2", *, tdc_offset_deg: float = 0.0, cam_times=None,
                 cam_deg: float | None = None, max_repairs: int = 2, source: str = "edges") -> Decoded:
    """A speed trace from the edge times [s] of a crank wheel (``wheel``: a name, ``"auto"`` or a :class:`CrankWheel`).

    ``tdc_offset_deg``: crank angle [deg] of cylinder 1's firing TDC after tooth 0 (the first edge
    after the gap); ``cam_times`` [s]: rising cam edges, one per cycle, at ``cam_deg`` [deg] of
    the 720 deg cycle (None: somewhere in 0-360). The trace's speed is the mean since the
    previous edge; its first row is tooth 0 of the first complete revolution.
    """
    t_all = np.asarray(times, dtype=np.float64).ravel()
    if t_all.size < 8:
        raise InputError(f"{source}: {t_all.size} edges; too few for a crank wheel")
    if not np.all(np.isfinite(t_all)):
        raise InputError(f"{source}: an edge time is not finite at row {int(np.flatnonzero(~np.isfinite(t_all))[0]) + 1}")
    check_time(t_all, "edge times", source, strict=False)
    if max_repairs < 0:
        raise InputError(f"max_repairs: must not be negative, got {max_repairs}")
    t, rejected = _reject_glitches(t_all)
    t, removed = _remove_extras(t)
    pos, k, dev = _positions(t)
    detected = None
    if isinstance(wheel, CrankWheel):
        w = wheel
    elif str(wheel).strip().lower() == "auto":
        w = detected = detect_wheel(pos, k, t)
    else:
        w = CrankWheel.parse(wheel)
    if w.gap_count == 0:
        raise InputError(f"wheel {w.name}: has no gap; decoding needs a missing-tooth wheel")
    if not np.any(k >= 2):
        ratio = float(np.max(np.diff(t)) / np.median(np.diff(t)))
        raise InputError(f"{source}: no gap found in {t.size} edges (t = {t[0]:.6g} to {t[-1]:.6g} s): the widest "
                         f"tooth period is {ratio:.2g}x the median; is it wheel {w.name}?")
    n = w.positions
    o, share = _orientation(pos, w)
    if share < FIT_SHARE:
        try:
            seen = detect_wheel(pos, k, t).name
        except InputError:
            seen = "no recurring gap"
        raise InputError(f"wheel {w.name}: the tooth count fits no wheel {w.name} (only {share:.0%} of its gaps or "
                         f"teeth match; the recording looks like {seen}, t = {t[0]:.6g} to {t[-1]:.6g} s); try --wheel auto")
    mask = w.mask
    resid = (pos - o) % n
    # extra edges: at a position where the wheel has no tooth, or a second edge at one position
    extra = ~mask[resid] | np.concatenate([[False], np.diff(pos) == 0])
    if np.any(extra):
        removed = np.sort(np.concatenate([removed, t[extra]]))
        keep = ~extra
        interval_dev = np.concatenate([[0.0], dev])[keep]
        t, pos = t[keep], pos[keep]
    else:
        interval_dev = np.concatenate([[0.0], dev])
    p0 = pos[0] + (o - pos[0]) % n  # tooth 0 of the first complete revolution
    p_end = pos[-1] - (pos[-1] - o) % n
    revolutions = (p_end - p0) // n
    if revolutions < MIN_REVOLUTIONS:
        raise InputError(f"{source}: too few revolutions: {max(revolutions, 0)} complete (t = {t[0]:.6g} to "
                         f"{t[-1]:.6g} s); need at least {MIN_REVOLUTIONS}")
    tooth_angle = w.tooth_angles_deg
    order = np.cumsum(mask) - 1  # tooth index of each wheel position

    def angle(p):  # nominal wheel angle [deg], cumulative from p0
        return 360.0 * ((p - p0) // n) + tooth_angle[order[(p - o) % n]]

    every = np.arange(p0, p_end + 1)
    expected = every[mask[(every - o) % n]]
    seen = np.zeros(p_end - p0 + 1, dtype=bool)
    inside = pos[(pos >= p0) & (pos <= p_end)]
    seen[inside - p0] = True
    missing = expected[~seen[expected - p0]]
    inserted = _interpolate_time(angle(missing), angle(pos), t)
    # repairs and bad intervals per revolution
    rev_of = lambda p: (np.asarray(p) - p0) // n  # noqa: E731
    removed_pos = np.interp(removed, t, pos.astype(float)) if removed.size else np.empty(0)
    bad = np.zeros(revolutions, dtype=int)
    for where in (missing, removed_pos[(removed_pos >= p0) & (removed_pos < p_end)]):
        r = rev_of(np.floor(where).astype(np.int64))
        r = r[(r >= 0) & (r < revolutions)]
        np.add.at(bad, r, 1)
    unreconciled = np.zeros(revolutions, dtype=bool)
    r = rev_of(pos[interval_dev > UNRECONCILED] - 1)
    unreconciled[r[(r >= 0) & (r < revolutions)]] = True
    good = (bad <= max_repairs) & ~unreconciled
    if not np.any(good):
        raise InputError(f"{source}: every revolution needs more than {max_repairs} repairs (t = {t[0]:.6g} to "
                         f"{t[-1]:.6g} s); is it wheel {w.name}, the right channel and edge?")
    # the longest run of good revolutions
    edges_good = np.diff(np.concatenate([[0], good.astype(int), [0]]))
    run_start, run_end = np.flatnonzero(edges_good == 1), np.flatnonzero(edges_good == -1)
    longest = int(np.argmax(run_end - run_start))
    r0, r1 = int(run_start[longest]), int(run_end[longest])
    if r1 - r0 < MIN_REVOLUTIONS:
        raise InputError(f"{source}: too few revolutions: the longest run of good ones has {r1 - r0} "
                         f"(t = {t[0]:.6g} to {t[-1]:.6g} s); need at least {MIN_REVOLUTIONS}")
    all_pos = np.concatenate([pos, missing])
    all_t = np.concatenate([t, inserted])
    sort = np.argsort(all_pos)
    all_pos, all_t = all_pos[sort], all_t[sort]
    lo, hi = p0 + r0 * n, p0 + r1 * n
    sel = (all_pos >= lo) & (all_pos <= hi)
    edge_pos, edge_t = all_pos[sel], all_t[sel]
    nominal = angle(edge_pos) - angle(lo)
    # the speed of the first row: since the tooth before it, where that edge is known
    before = np.flatnonzero(all_pos < lo)
    prev_step = (angle(lo) - angle(all_pos[before[-1]])) if before.size else None
    dt = np.diff(edge_t)
    speed = np.radians(np.diff(nominal)) / dt
    first = np.radians(prev_step) / (edge_t[0] - all_t[before[-1]]) if before.size else speed[0]
    speed = np.concatenate([[first], speed])
    mean_speed = float(np.radians(nominal[-1]) / (edge_t[-1] - edge_t[0]))
    if not MIN_SPEED <= mean_speed <= MAX_SPEED:
        raise InputError(f"{source}: the engine would turn at {mean_speed:.4g} rad/s on average (t = {edge_t[0]:.6g} to "
                         f"{edge_t[-1]:.6g}); is the time in seconds? (name the unit in the header, e.g. 'Time [ms]')")
    # phase: which revolution holds cylinder 1's firing
    base = (-float(tdc_offset_deg)) % 720.0
    crank0 = base + nominal  # first revolution taken as the firing one
    phase_known, cam_report = False, None
    if cam_times is not None:
        cam = np.asarray(cam_times, dtype=np.float64)
        cam = cam[(cam >= edge_t[0]) & (cam <= edge_t[-1])]
        if cam.size:
            a = np.interp(cam, edge_t, crank0) % 720.0
            if cam_deg is None:
                votes = (a % 720.0 >= 360.0).astype(int)  # shift by 360 if the cam rose in the second half
            else:
                votes = (_circular(a + 360.0 - cam_deg) < _circular(a - cam_deg)).astype(int)
            shift = int(np.round(np.mean(votes)))
            phase_known = True
            cam_report = {"edges": int(cam.size), "disagree": int(np.sum(votes != shift)),
                          "cam_deg": None if cam_deg is None else float(cam_deg),
                          "cam_angle_deg": [float(v) for v in (a[:8] + 360.0 * shift) % 720.0]}
            crank0 = crank0 + 360.0 * shift
        else:
            cam_report = {"edges": 0, "disagree": 0, "cam_deg": cam_deg, "cam_angle_deg": []}
    start = crank0[0] % 720.0
    crank = crank0 - crank0[0] + start
    trace = validate_trace({"crank_angle_deg": crank, "speed_rad_s": speed, "time_s": edge_t}, source,
                           phase_known=phase_known)
    in_run = lambda x: x[(x >= edge_t[0]) & (x <= edge_t[-1])]  # noqa: E731
    dropped = []
    for r in np.flatnonzero(~good):
        ta = np.interp(angle(p0 + r * n), angle(all_pos), all_t)
        tb = np.interp(angle(p0 + (r + 1) * n), angle(all_pos), all_t)
        reason = "unreconciled edge interval" if unreconciled[r] else f"{bad[r]} repairs"
        dropped.append((float(ta), float(tb), reason))
    ins_kept, rem_kept = in_run(inserted), in_run(removed)
    diagnostics = {
        "source": source,
        "wheel": w.name,
        "wheel_detected": None if detected is None else detected.name,
        "positions": int(n),
        "teeth": int(w.teeth),
        "edges_found": int(t_all.size),
        "revolutions": int(r1 - r0),
        "gaps": int((r1 - r0) * w.gap_count),
        "time_start_s": float(edge_t[0]),
        "time_end_s": float(edge_t[-1]),
        "edges_rejected": {"count": int(rejected.size), "times_s": [float(v) for v in rejected[:50]]},
        "edges_removed": {"count": int(removed.size), "times_s": [float(v) for v in removed[:50]]},
        "edges_inserted": {"count": int(inserted.size), "times_s": [float(v) for v in inserted[:50]]},
        "revolutions_dropped": [{"start_s": a, "end_s": b, "reason": why} for a, b, why in dropped],
        "revolutions_cut": int(revolutions - (r1 - r0)),
        "in_trace": {"inserted": int(ins_kept.size), "removed": int(rem_kept.size)},
        "tdc_offset_deg": float(tdc_offset_deg),
        "phase_known": phase_known,
        "cam": cam_report,
        "start_angle_deg": float(start),
        "speed_mean_rad_s": mean_speed,
        "speed_min_rad_s": float(speed[1:].min()),
        "speed_max_rad_s": float(speed[1:].max()),
        "rows": int(edge_t.size),
    }
    # the short keys other tools read (docs/decode.md): counts and the mean speed [rad/s]
    diagnostics.update(edges=int(t_all.size), rejected=int(rejected.size), inserted=int(inserted.size),
                       mean_speed=mean_speed)
    return Decoded(trace=trace, diagnostics=diagnostics, edge_times=edge_t, rejected=rejected, removed=removed,
                   inserted=inserted, dropped=[(a, b) for a, b, _ in dropped])


def decode(recording, wheel: str | CrankWheel = "60-2", *, fmt: str | None = None, channel=None, time_channel=None,
           edge: str = "rising", tdc_offset_deg: float = 0.0, cam_channel=None, cam_deg: float | None = None,
           hysteresis: float = HYSTERESIS, max_repairs: int = 2) -> Decoded:
    """Decode a raw crank-sensor recording into a speed trace (docs/decode.md).

    Parameters
    ----------
    recording : str, Path or RawRecording
        Delimited text or MDF4: sampled voltages, a logic analyser's edge log, or edge times.
    wheel : str or CrankWheel
        ``"60-2"``, ``"36-2-1"``, tooth angles ``"0,6,12,..."`` [deg], or ``"auto"``.
    fmt : str, optional
        ``analog``, ``edges`` or ``times``: forces the kind (default: detected from the content).
    channel, time_channel, cam_channel : int or str, optional
        Column numbers (from 1, as in the file) or header names; default time: the first
        column, channel: the first other one, cam: none.
    edge : str
        ``rising`` or ``falling``: the crossing that marks a tooth.
    tdc_offset_deg : float
        Crank angle of cylinder 1's firing TDC after tooth 0 (the first edge after the gap) [deg].
    cam_deg : float, optional
        Angle of the 720 deg cycle, from cylinder 1's firing TDC, at which the cam signal rises
        [deg]; default: somewhere in 0-360.
    hysteresis : float
        Band half-width of the analog edge detection, a share of the local half amplitude.
    max_repairs : int
        A revolution with more inserted or removed edges is dropped.

    Returns
    -------
    Decoded
        ``trace`` (phase known with a cam channel), ``diagnostics`` (JSON-ready), the edge
        times and the repaired places [s]. :class:`InputError` names any problem of the recording.
    """
    rec = recording if isinstance(recording, RawRecording) else read_raw(recording, fmt, time_channel=time_channel,
                                                                          channel=channel)
    kind = fmt or rec.kind
    extra = {"format": kind, "text": rec.fmt, "edge": edge}
    cam_times = None
    if kind == "times":
        name = rec.column(channel, len(rec.names), "channel")
        times = rec.columns[name]
        extra["channel"] = name
    else:
        t_name = rec.column(time_channel, 1, "time_channel")
        default = next((i for i, nm in enumerate(rec.names, 1) if nm != t_name), None)
        if default is None:
            raise InputError(f"{rec.source}: only a time column; no sensor channel")
        c_name = rec.column(channel, default, "channel")
        if c_name == t_name:
            raise InputError(f"channel: {c_name!r} is the time column")
        time = rec.columns[t_name]
        check_time(time, t_name, rec.source, strict=kind == "analog")
        extra |= {"channel": c_name, "time_channel": t_name, "samples": int(time.size)}
        if kind == "analog":
            found = analog_edges(time, rec.columns[c_name], edge=edge, hysteresis=hysteresis, name=c_name)
            times = found.times
            extra |= {"sample_rate_hz": float((time.size - 1) / (time[-1] - time[0])),
                      "amplitude_min": float(found.amplitude.min()), "amplitude_max": float(found.amplitude.max())}
        else:
            times = digital_edges(time, rec.columns[c_name], edge=edge, name=c_name)
        if cam_channel is not None:
            cam_name = rec.column(cam_channel, None, "cam_channel")
            cam_times = digital_edges(time, rec.columns[cam_name], edge="rising", name=cam_name)
            extra["cam_channel"] = cam_name
    if cam_channel is not None and kind == "times":
        raise InputError("cam_channel: a column of edge times has no cam channel")
    result = decode_edges(times, wheel, tdc_offset_deg=tdc_offset_deg, cam_times=cam_times, cam_deg=cam_deg,
                          max_repairs=max_repairs, source=rec.source)
    diagnostics = {"source": rec.source, **extra, **{k: v for k, v in result.diagnostics.items() if k != "source"}}
    return Decoded(trace=result.trace, diagnostics=diagnostics, edge_times=result.edge_times, rejected=result.rejected,
                   removed=result.removed, inserted=result.inserted, dropped=result.dropped)


def plot_decoded(result: Decoded, *, ax=None, path: str | Path | None = None):
    """Speed [rad/s] against time [s], with rejected, removed and inserted edges and dropped
    revolutions marked, into ``ax`` (default: a new figure), written to ``path`` if given."""
    from ..plotting import axes_for, finish_figure

    fig, (ax,), created = axes_for(ax, 1, figsize=(9, 4))
    tr = result.trace
    ax.plot(tr.time_s[1:], tr.speed_rad_s[1:], "-", lw=0.7, color="C0", label="speed (mean since the previous edge)")
    speed_at = lambda x: np.interp(x, tr.time_s, tr.speed_rad_s)  # noqa: E731
    for times, style, label in ((result.inserted, "v", "inserted edge"), (result.removed, "x", "removed edge"),
                                (result.rejected, "|", "rejected edge (glitch)")):
        if np.size(times):
            ax.plot(times, speed_at(times), style, ms=6, label=f"{label} ({np.size(times)})")
    for i, (a, b) in enumerate(result.dropped):
        ax.axvspan(a, b, color="C3", alpha=0.15, label="dropped revolution" if i == 0 else None)
    d = result.diagnostics
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [rad/s]")
    ax.set_title(f"{Path(str(d.get('source', ''))).name}: wheel {d['wheel']}, {d['revolutions']} revolutions, "
                 f"phase {'known' if d['phase_known'] else 'unknown'}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return finish_figure(fig, path, created)
