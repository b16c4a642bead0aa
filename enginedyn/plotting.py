"""Matplotlib figures from results (imported lazily; Agg backend, files only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    from .io.files import atomic_write

    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=130, bbox_inches="tight"))
    return path


def plot_steady_state(orbit, path: str | Path) -> Path:
    """Speed vs crank angle over 720 deg (every coordinate), and the twist for a flexible model."""
    plt = _pyplot()
    wf = orbit.waveforms
    angle = np.asarray(wf["crank_angle_deg"])
    flexible = orbit.model == "flexible"
    fig, axes = plt.subplots(2 if flexible else 1, 1, figsize=(8, 6 if flexible else 3.8), sharex=True, squeeze=False)
    ax = axes[0, 0]
    speeds = sorted(k for k in wf if k.startswith("speed_") and k != "speed_load")
    for key in speeds:
        ax.plot(angle, wf[key], lw=0.9, label=f"throw {key.split('_')[1]}")
    ax.plot(angle, wf["speed"], "k", lw=1.6, label="flywheel / load" if flexible else "crank")
    ax.axhline(orbit.mean_speed, color="0.5", ls=":", lw=0.8)
    ax.set_ylabel("speed [rad/s]")
    ax.set_title(f"{orbit.config_name or 'steady state'}: mean {orbit.mean_speed:.3f} rad/s "
                 f"({orbit.mean_speed_rpm:.0f} rpm), {'stable' if orbit.stable else 'unstable'}", fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    if flexible:
        tw = axes[1, 0]
        for key in sorted(k for k in wf if k.startswith("twist_")):
            tw.plot(angle, 1e3 * np.asarray(wf[key]), lw=0.9, label=key.replace("twist_", "").replace("_", "-"))
        tw.set_ylabel("twist [mrad]")
        tw.legend(fontsize=7, ncol=3)
        tw.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("crank angle of the flywheel [deg]")
    axes[-1, 0].set_xlim(0, 720)
    axes[-1, 0].set_xticks(np.arange(0, 721, 90))
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_branch(branch, path: str | Path) -> Path:
    """Mean speed vs the parameter: stable parts solid, unstable dashed, special points marked."""
    plt = _pyplot()
    cols = branch.columns()
    value, speed, stable = cols["value"], cols["mean_speed"], cols["stable"].astype(bool)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for k in range(len(value) - 1):
        solid = stable[k] and stable[k + 1]
        ax.plot(value[k:k + 2], speed[k:k + 2], "k-" if solid else "k--", lw=1.4 if solid else 1.0)
    markers = {"fold": "o", "period_doubling": "s", "neimark_sacker": "D", "stall": "x"}
    for sp in branch.special_points:
        ax.plot(sp.value, sp.mean_speed, markers.get(sp.type, "*"), color="C3", ms=7, label=sp.type)
    handles, labels = ax.get_legend_handles_labels()
    if labels:
        unique = dict(zip(labels, handles))
        ax.legend(unique.values(), unique.keys(), fontsize=8)
    ax.set_xlabel(branch.parameter)
    ax.set_ylabel("mean speed [rad/s]")
    ax.set_title(f"{branch.config_name}: {len(value)} points (solid stable, dashed unstable)", fontsize=9)
    ax.grid(alpha=0.3)
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_tornado(result, path: str | Path, top: int = 12) -> Path:
    """Tornado plot: the elasticities of every output, largest |elasticity| on top."""
    plt = _pyplot()
    names = [n for n in result.values if result.derivatives.get(n)]
    fig, axes = plt.subplots(1, len(names), figsize=(4.6 * len(names), 0.32 * top + 1.4), squeeze=False)
    for ax, name in zip(axes[0], names):
        rows = [r for r in result.ranked(name) if r[1] is not None][:top][::-1]
        labels = [key.split(".", 1)[-1] for key, _, _ in rows]
        values = np.array([e for _, e, _ in rows])
        ax.barh(np.arange(len(rows)), values, color=np.where(values >= 0, "C0", "C3"))
        ax.set_yticks(np.arange(len(rows)), labels, fontsize=7)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_title(f"{name} = {result.values[name]:.5g}", fontsize=9)
        ax.set_xlabel("elasticity (p / y) dy/dp", fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(f"{result.config_name}: sensitivities of the steady state", fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out
