"""Raw recordings as a crank sensor and a DAQ give them, for tests and docs (docs/decode.md).

A :class:`Motion` is the wheel's angle (of the flywheel or of throw 1) against time: of a
steady orbit (exact passage times of its collocation polynomials, tiled over the cycles) or of
a simulated transient (cubic Hermite interpolation of the sampled angle and speed). From it:
the true edge times of a wheel, a VR voltage (speed times the derivative of the flux of a smooth tooth profile, with noise and a DC
offset), a Hall voltage (a square wave with finite rise time), a cam channel, and a logic
analyser's edge log (timer quantisation, contact bounce). Angles are crank angles [deg] from
cylinder 1's firing TDC; tooth 0 sits at ``-tdc_offset_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .wheel import CrankWheel

GRID_PER_PITCH = 16  # angle grid points per tooth pitch of a motion


@dataclass(frozen=True)
class Motion:
    """The wheel's angle ``angle_deg`` [deg, increasing] at ``time`` [s], on a grid fine enough to interpolate linearly."""

    angle_deg: np.ndarray
    time: np.ndarray

    @classmethod
    def steady(cls, orbit, cycles: float, *, start_deg: float = 0.0, extra_deg=(), location: str = "flywheel") -> "Motion":
        """``cycles`` cycles of a steady orbit from the crank angle ``start_deg``; ``extra_deg``:
        angles put on the grid; ``location``: the angle of the flywheel or of the crank (throw 1,
        :func:`~enginedyn.solvers.orbit.load_angles`)."""
        from ..solvers.orbit import passage_times

        step = 360.0 / 60 / GRID_PER_PITCH
        extra = np.asarray(extra_deg, dtype=float)
        span = start_deg + 720.0 * cycles
        extra = extra[(extra >= start_deg) & (extra <= span)]
        grid = np.unique(np.concatenate([start_deg + np.arange(0.0, 720.0 * cycles + 1e-9, step), extra, [span]]))
        base = np.floor(grid[0] / 720.0) * 720.0
        n_cycle = np.floor((grid - base) / 720.0)
        frac = np.round(grid - base - 720.0 * n_cycle, 9)  # the same angles of every cycle, once
        distinct, where = np.unique(frac, return_inverse=True)
        local = passage_times(orbit, np.radians(base + np.concatenate([[0.0], distinct, [720.0]])), location)
        exact = local[1:-1][where.ravel()] + n_cycle * local[-1]
        return cls(angle_deg=grid, time=exact - exact[0])

    @classmethod
    def history(cls, result, *, location: str = "flywheel", extra_deg=()) -> "Motion":
        """The angle history of a simulation (``enginedyn.simulate``), flywheel or crank (throw 1),
        while it turns forward (:func:`forward_history`)."""
        deg, t, w, _ = forward_history(result, location=location)
        step = 360.0 / 60 / GRID_PER_PITCH
        grid = np.arange(deg[0], deg[-1], step)
        extra = np.asarray(extra_deg, dtype=float)
        grid = np.unique(np.concatenate([grid, extra[(extra >= deg[0]) & (extra <= deg[-1])]]))
        return cls(angle_deg=grid, time=hermite(deg, t, 1.0 / w, grid))

    def time_at(self, angle_deg) -> np.ndarray:
        return np.interp(angle_deg, self.angle_deg, self.time)

    def angle_at(self, t) -> np.ndarray:
        return np.interp(t, self.time, self.angle_deg)

    def speed_at(self, t) -> np.ndarray:
        """Speed [rad/s] (the slope of the grid cell)."""
        slope = np.radians(np.diff(self.angle_deg)) / np.diff(self.time)
        i = np.clip(np.searchsorted(self.time, t) - 1, 0, slope.size - 1)
        return slope[i]


def forward_history(result, *, location: str = "flywheel") -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Angle [deg], time [s] and speed [deg/s] of a simulation's flywheel (or ``crank``: throw 1)
    from its first sample of positive speed to the last before the speed reaches 0 again, and
    whether it does (a stall, or a start from rest that never turns)."""
    states = result.states
    if location == "crank" and "theta_1" in states:
        a, w = states["theta_1"], states["omega_1"]
    else:
        a = states[result.reference]
        w = states["omega_L"] if result.reference == "psi" else states["omega"]
    forward = np.flatnonzero(w > 0)
    if forward.size < 2:
        raise InputError("history: the engine does not turn forward; edges need it turning")
    first = int(forward[0])
    stops = np.flatnonzero(w[first:] <= 0)
    last = first + (int(stops[0]) if stops.size else w.size - first)
    if last - first < 2:
        raise InputError(f"history: the engine turns forward for one sample only (t = {result.t[first]:.4g} s)")
    return np.degrees(a[first:last]), result.t[first:last], np.degrees(w[first:last]), bool(stops.size)


def hermite(x, y, dy, xq):
    """Cubic Hermite interpolation of y(x) with derivatives dy at increasing nodes x."""
    i = np.clip(np.searchsorted(x, xq) - 1, 0, x.size - 2)
    h = x[i + 1] - x[i]
    s = (xq - x[i]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y[i] + (s3 - 2 * s2 + s) * h * dy[i]
            + (-2 * s3 + 3 * s2) * y[i + 1] + (s3 - s2) * h * dy[i + 1])


def tooth_crank_angles(wheel: CrankWheel, lo_deg: float, hi_deg: float, *, tdc_offset_deg: float = 0.0,
                       tooth_errors_deg=None) -> tuple[np.ndarray, np.ndarray]:
    """Crank angles [deg] of every tooth edge in [lo, hi] (tooth 0 at -tdc_offset_deg + 360 r,
    off by the tooth errors) and the tooth index of each."""
    ang = wheel.tooth_angles_deg + (0.0 if tooth_errors_deg is None else np.asarray(tooth_errors_deg, dtype=float))
    r = np.arange(math.floor((lo_deg + tdc_offset_deg) / 360.0) - 1, math.ceil((hi_deg + tdc_offset_deg) / 360.0) + 1)
    all_ = (ang[None, :] + 360.0 * r[:, None] - tdc_offset_deg).ravel()
    index = np.tile(np.arange(wheel.teeth), r.size)
    keep = (all_ >= lo_deg) & (all_ <= hi_deg)
    return all_[keep], index[keep]


def vr_voltage(motion: Motion, t: np.ndarray, teeth_deg: np.ndarray, pitch_deg: float, *, volts_per_rad_s: float = 0.02,
               gains=None, width: float = 0.25, offset: float = 0.05, noise: float = 0.0, rng=None) -> np.ndarray:
    """VR voltage at times ``t``: speed times minus the flux derivative of Gaussian teeth of
    ``width`` pitches at ``teeth_deg`` (rising zero crossing at each tooth's centre), + offset + noise [V]."""
    theta = motion.angle_at(t)
    omega = motion.speed_at(t)
    gains = np.ones(teeth_deg.size) if gains is None else np.asarray(gains, dtype=float)
    i = np.searchsorted(teeth_deg, theta)
    shape = np.zeros(t.size)
    for d in (-2, -1, 0, 1):
        j = np.clip(i + d, 0, teeth_deg.size - 1)
        x = (theta - teeth_deg[j]) / (pitch_deg * width)
        shape += gains[j] * x * np.exp(0.5 - 0.5 * x * x)
    v = volts_per_rad_s * omega * shape + offset
    if noise:
        v = v + noise * (rng or np.random.default_rng()).standard_normal(t.size)
    return v


def hall_voltage(motion: Motion, t: np.ndarray, teeth_deg: np.ndarray, pitch_deg: float, *, high: float = 5.0,
                 rise_time: float = 5e-6, noise: float = 0.0, rng=None) -> np.ndarray:
    """Hall voltage: ``high`` from each tooth's edge for half a pitch, edges of ``rise_time`` [s] (logistic)."""
    theta = motion.angle_at(t)
    width = np.degrees(motion.speed_at(t)) * rise_time  # deg
    i = np.searchsorted(teeth_deg, theta)
    v = np.zeros(t.size)
    for d in (-1, 0):
        j = np.clip(i + d, 0, teeth_deg.size - 1)
        x = theta - teeth_deg[j]
        v += 1.0 / (1.0 + np.exp(-np.clip(x / width, -50, 50))) - 1.0 / (1.0 + np.exp(-np.clip((x - pitch_deg / 2) / width, -50, 50)))
    v = high * v
    if noise:
        v = v + noise * (rng or np.random.default_rng()).standard_normal(t.size)
    return v


def cam_level(motion: Motion, t: np.ndarray, cam_deg: float, *, high: float = 5.0, width_deg: float = 180.0) -> np.ndarray:
    """A cam sensor: ``high`` for ``width_deg`` of crank from ``cam_deg`` of every 720 deg cycle."""
    phase = np.mod(motion.angle_at(t) - cam_deg, 720.0)
    return np.where(phase < width_deg, high, 0.0)


def edge_log(rise: np.ndarray, fall: np.ndarray, *, tick: float, bounces: int = 0, bounce_s: float = 3e-6,
             cam_rise=None, cam_fall=None, rng=None) -> dict[str, np.ndarray]:
    """A logic analyser's rows: the time of every transition (floored to the timer ``tick`` [s])
    and the levels of the crank (and cam) channel after it; ``bounces`` rising edges bounce
    (fall and rise again ``bounce_s`` apart)."""
    rng = rng or np.random.default_rng()
    ev_t = [rise, fall]
    ev_ch = [np.zeros(rise.size, int), np.zeros(fall.size, int)]
    ev_lv = [np.ones(rise.size, int), np.zeros(fall.size, int)]
    if bounces:
        pick = rng.choice(rise.size, size=min(bounces, rise.size), replace=False)
        ev_t += [rise[pick] + bounce_s, rise[pick] + 2 * bounce_s]
        ev_ch += [np.zeros(pick.size, int)] * 2
        ev_lv += [np.zeros(pick.size, int), np.ones(pick.size, int)]
    if cam_rise is not None:
        ev_t += [cam_rise, cam_fall]
        ev_ch += [np.ones(cam_rise.size, int), np.ones(cam_fall.size, int)]
        ev_lv += [np.ones(cam_rise.size, int), np.zeros(cam_fall.size, int)]
    t, ch, lv = (np.concatenate(v) for v in (ev_t, ev_ch, ev_lv))
    order = np.argsort(t, kind="stable")
    t, ch, lv = np.floor(t[order] / tick) * tick, ch[order], lv[order]
    out = {"Time [s]": t}
    for c, name in ((0, "Channel 0"), (1, "Channel 1")):
        if c == 1 and cam_rise is None:
            break
        sel = ch == c
        idx = np.where(sel, np.arange(t.size), -1)
        np.maximum.accumulate(idx, out=idx)
        levels = np.where(idx >= 0, lv[np.maximum(idx, 0)], 1 - lv[sel][0] if np.any(sel) else 0)
        out[name] = levels.astype(float)
    return out


def raw_recording(motion: Motion, wheel: CrankWheel, kind: str = "analog", *, sample_rate: float = 50e3,
                  tdc_offset_deg: float = 0.0, tooth_errors_deg=None, cam_deg: float | None = None,
                  noise: float = 0.01, volts_per_rad_s: float = 0.02, gains=None, bounces: int = 3,
                  seed: int | None = None) -> dict:
    """What a DAQ records of ``motion``: ``kind`` ``analog`` (VR), ``hall`` or ``edges`` (a logic analyser's log).

    ``noise`` [V] white noise of the analog signals; ``gains`` per tooth (a weak tooth: < the
    hysteresis); for ``edges`` the timer tick is 1/``sample_rate``. Returns ``columns`` (file
    order), the true ``edge_times`` [s] and ``edge_angle_deg`` (crank angles) of the crank
    teeth, and ``cam_times`` [s].
    """
    if kind not in ("analog", "hall", "edges"):
        raise InputError(f"raw: expected analog, hall or edges, got {kind!r}")
    if not sample_rate > 0:
        raise InputError(f"sample_rate: must be > 0, got {sample_rate}")
    rng = np.random.default_rng(seed)
    lo, hi = motion.angle_deg[0], motion.angle_deg[-1]
    pitch = 360.0 / wheel.positions
    teeth, index = tooth_crank_angles(wheel, lo - 2 * pitch, hi + 2 * pitch, tdc_offset_deg=tdc_offset_deg,
                                      tooth_errors_deg=tooth_errors_deg)
    inside = (teeth >= lo) & (teeth <= hi)
    edge_times = motion.time_at(teeth[inside])
    cam_times = None
    if cam_deg is not None:
        r = np.arange(math.floor(lo / 720.0), math.ceil(hi / 720.0) + 1)
        cam_a = cam_deg + 720.0 * r
        cam_times = motion.time_at(cam_a[(cam_a >= lo) & (cam_a <= hi)])
    out = {"edge_times": edge_times, "edge_angle_deg": teeth[inside], "tooth": index[inside], "cam_times": cam_times}
    if kind == "edges":
        fall_a = teeth + pitch / 2
        fall = motion.time_at(fall_a[(fall_a >= lo) & (fall_a <= hi)])
        cam = {}
        if cam_deg is not None:
            cf = cam_a + 180.0
            cam = {"cam_rise": cam_times, "cam_fall": motion.time_at(cf[(cf >= lo) & (cf <= hi)])}
        out["columns"] = edge_log(edge_times, fall, tick=1.0 / sample_rate, bounces=bounces, rng=rng, **cam)
        return out
    t = np.arange(motion.time[0], motion.time[-1], 1.0 / sample_rate)
    if kind == "analog":
        g = None if gains is None else np.asarray(gains, dtype=float)[index]
        v = vr_voltage(motion, t, teeth, pitch, volts_per_rad_s=volts_per_rad_s, gains=g, noise=noise, rng=rng)
    else:
        v = hall_voltage(motion, t, teeth, pitch, noise=noise, rng=rng)
    cols = {"time_s": t, "crank_V": v}
    if cam_deg is not None:
        cols["cam_V"] = cam_level(motion, t, cam_deg)
    out["columns"] = cols
    return out


def write_raw(path, columns: dict[str, np.ndarray]):
    """A raw recording to CSV (header row), or to MDF4 for ``.mf4`` (the first column as the time master), atomically."""
    from pathlib import Path

    from ..io.files import atomic_path, write_csv

    path = Path(path)
    if path.suffix.lower() != ".mf4":
        return write_csv(path, columns)
    try:
        from asammdf import MDF, Signal
    except ImportError:
        raise InputError(f"{path}: writing MDF files needs asammdf (pip install 'enginedyn[mdf]')") from None
    names = list(columns)
    time = np.asarray(columns[names[0]], dtype=float)
    mdf = MDF(version="4.10")
    mdf.append([Signal(np.asarray(columns[n], dtype=float), time, name=n) for n in names[1:]])
    with atomic_path(path) as tmp:  # a unique name: runs writing the same recording never share it
        written = Path(mdf.save(tmp, overwrite=True))
        if written != tmp:
            written.replace(tmp)
    return path
