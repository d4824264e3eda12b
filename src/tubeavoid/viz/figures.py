"""Time histories of a run: attitude, rates, velocity, speed, separation, Kalman, clusters.

Every ``render_*`` function takes series dicts of :mod:`tubeavoid.viz.series`,
draws one figure (:func:`tubeavoid.viz.style.new_figure`) against time, with
the paper's lettered events as vertical lines, and writes a PNG. The
world-frame pictures are in :mod:`tubeavoid.viz.scene`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tubeavoid.viz.series import CL_CASES, EventMark
from tubeavoid.viz.style import (
    RUN_COLORS,
    new_figure,
    obstacle_color,
    right_legend_margins,
    save,
)

__all__ = [
    "render_attitude",
    "render_triplet",
    "render_speed",
    "render_separation",
    "render_kalman",
    "render_cluster",
]


def _event_lines(axes: Sequence[Any], marks: Sequence[EventMark]) -> None:
    """Dashed vertical lines at the lettered events, letters inside the top panel."""
    seen: list[float] = []
    x0, x1 = axes[0].get_xlim()
    close = 0.025 * (x1 - x0)
    level = 0
    for m in marks:
        if any(abs(m.time_s - t) < 1e-9 for t in seen):
            continue
        level = level + 1 if seen and abs(m.time_s - seen[-1]) < close else 0
        seen.append(m.time_s)
        for ax in axes:
            ax.axvline(m.time_s, color="#999999", lw=0.8, ls="--", zorder=0)
        axes[0].annotate(m.letter, (m.time_s, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(3, -3 - 13 * level), textcoords="offset points", fontsize=10,
                         fontweight="bold", color="#333333", va="top")


def _shade(axes: Sequence[Any], intervals: Sequence[tuple[float, float]], label: str) -> None:
    for i, (a, b) in enumerate(intervals):
        for k, ax in enumerate(axes):
            ax.axvspan(a, b, color="#ffd86b", alpha=0.25, lw=0,
                       label=label if (i == 0 and k == 0) else None, zorder=0)


def render_attitude(
    runs: dict[str, dict[str, Any]],
    title: str,
    path: str | Path,
    limit_deg: float,
    marks: Sequence[EventMark] = (),
    avoid: Sequence[tuple[float, float]] = (),
) -> Path:
    """Roll, pitch, yaw with the roll and pitch commands and their limit (Figs. 8, 17)."""
    fig = new_figure((10.5, 8.0), right_legend_margins(10.5, 2.4))
    axes = fig.subplots(3, 1, sharex=True)
    names = ("roll φ", "pitch θ", "yaw ψ")
    _shade(axes, avoid, "bounding tube avoiding")
    for i, (label, s) in enumerate(runs.items()):
        c = RUN_COLORS[i % 3]
        for k, ax in enumerate(axes):
            ax.plot(s["t"], s["angles_deg"][:, k], color=c, lw=1.6,
                    ls="-" if i == 0 else "--", label=f"{label}")
            if k < 2:
                ax.plot(s["t"], s["cmd_deg"][:, k], color=c, lw=0.9, ls=":",
                        label=f"{label}, command")
    for k in range(2):
        for sign in (1, -1):
            axes[k].axhline(sign * limit_deg, color="#b22222", lw=1.0, ls="-.",
                            label=f"±{limit_deg:g}° command limit" if sign > 0 else None)
        axes[k].set_ylim(-1.35 * limit_deg, 1.35 * limit_deg)
    for ax, n in zip(axes, names, strict=True):
        ax.set_ylabel(f"{n} (deg)")
        ax.grid(alpha=0.3)
    yaw_all = np.concatenate([s["angles_deg"][:, 2] for s in runs.values()])
    span = max(2.0, float(np.nanmax(np.abs(yaw_all))) * 1.3)
    axes[2].set_ylim(-span, span)
    _event_lines(axes, marks)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title, fontsize=12)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    return save(fig, path)


def render_triplet(
    runs: dict[str, dict[str, Any]],
    key: str,
    names: Sequence[str],
    unit: str,
    title: str,
    path: str | Path,
    marks: Sequence[EventMark] = (),
    avoid: Sequence[tuple[float, float]] = (),
) -> Path:
    """Three stacked time series of ``series[key][:, k]`` (body rates, body velocity)."""
    fig = new_figure((10.0, 8.0), right_legend_margins(10.0, 2.0))
    axes = fig.subplots(3, 1, sharex=True)
    _shade(axes, avoid, "bounding tube avoiding")
    for i, (label, s) in enumerate(runs.items()):
        for k, ax in enumerate(axes):
            ax.plot(s["t"], s[key][:, k], color=RUN_COLORS[i % 3], lw=1.5,
                    ls="-" if i == 0 else "--", label=label)
    for ax, n in zip(axes, names, strict=True):
        ax.set_ylabel(f"{n} ({unit})")
        ax.grid(alpha=0.3)
    _event_lines(axes, marks)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title, fontsize=12)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    return save(fig, path)


def render_speed(
    runs: dict[str, dict[str, Any]],
    title: str,
    path: str | Path,
    cruise_mps: float | None = None,
    marks: Sequence[EventMark] = (),
    avoid: Sequence[tuple[float, float]] = (),
) -> Path:
    """Speed of the vehicle (paper Figs. 11, 20)."""
    fig = new_figure((10.5, 4.6), right_legend_margins(10.5, 2.9, top=0.9, bottom=0.12))
    ax = fig.subplots()
    _shade([ax], avoid, "bounding tube avoiding")
    for i, (label, s) in enumerate(runs.items()):
        ax.plot(s["t"], s["speed"], color=RUN_COLORS[i % 3], lw=1.8,
                ls="-" if i == 0 else "--", label=f"{label}: |v|")
        ax.plot(s["t"], s["horizontal"], color=RUN_COLORS[i % 3], lw=0.9, ls=":",
                label=f"{label}: horizontal speed")
    if cruise_mps is not None:
        ax.axhline(cruise_mps, color="#b22222", lw=1.0, ls="-.",
                   label=f"position-loop speed limit {cruise_mps:g} m/s")
    top = max(float(np.nanmax(s["speed"])) for s in runs.values())
    ax.set_ylim(0.0, 1.2 * max(top, cruise_mps or 0.0))
    _event_lines([ax], marks)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=12)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    return save(fig, path)


def render_separation(
    runs: dict[str, dict[str, Any]],
    title: str,
    path: str | Path,
    marks: Sequence[EventMark] = (),
    zoom_m: float = 8.0,
) -> Path:
    """Distance to each obstacle's surface with margin, body radius and sensor events (12, 22).

    With one obstacle the runs are told apart by colour, with several the
    obstacles are (runs by line style).
    """
    fig = new_figure((11.5, 8.0), right_legend_margins(11.5, 3.3, left=0.09))
    full, zoom = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 1.1))
    first = next(iter(runs.values()))
    n_obs = first["separation"].shape[1]
    for i, (label, s) in enumerate(runs.items()):
        ls = "-" if i == 0 else "--"
        for j in range(n_obs):
            name = f"obstacle {j + 1}" if n_obs > 1 else "obstacle"
            col = RUN_COLORS[i % 3] if n_obs == 1 else obstacle_color(j)
            for ax in (full, zoom):
                ax.plot(s["t"], s["separation"][:, j], color=col, lw=1.7, ls=ls,
                        label=f"{label}: {name}" if ax is full else None)
            zoom.plot(s["min_t"][j], s["min_d"][j], "v", color=col, ms=9, mec="k",
                      label=f"{label}: min {s['min_d'][j]:.2f} m at {s['min_t'][j]:.2f} s"
                      + (f" ({name})" if n_obs > 1 else ""))
        if i == 0:
            ok = np.isfinite(s["detect_t"])
            full.plot(s["detect_t"][ok], s["detect_d"][ok], "^", color="k", ms=9,
                      mfc="white", label="detection: first scan with returns")
            ok = np.isfinite(s["exit_t"])
            full.plot(s["exit_t"][ok], s["exit_d"][ok], "s", color="k", ms=8,
                      mfc="white", label="exit: surface leaves sensor range")
    full.axhline(first["sensor_range"], color="#444444", lw=1.0, ls="-.",
                 label=f"sensor range {first['sensor_range']:g} m")
    for ax in (full, zoom):
        ax.axhline(first["margin"], color="#b22222", lw=1.0, ls="--",
                   label=f"safety margin {first['margin']:g} m" if ax is full else None)
        ax.axhline(first["body_radius"], color="#b22222", lw=1.2, ls=":",
                   label=f"body radius {first['body_radius']:g} m (collision)"
                   if ax is full else None)
        ax.grid(alpha=0.3)
    top = max(float(np.nanmax(s["separation"])) for s in runs.values())
    full.set_ylim(0.0, min(top * 1.05, 3.0 * first["sensor_range"]))
    zoom.set_ylim(0.0, zoom_m)
    _event_lines([full, zoom], marks)
    full.set_ylabel("distance to surface (m)")
    zoom.set_ylabel(f"distance to surface (m)\nzoom 0-{zoom_m:g} m")
    zoom.set_xlabel("time (s)")
    full.set_title(title, fontsize=12)
    full.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    zoom.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return save(fig, path)


def _robust_ylim(truth: np.ndarray, est: np.ndarray, settled: np.ndarray) -> tuple[float, float]:
    vals = np.concatenate([truth[np.isfinite(truth)], est[settled & np.isfinite(est)]])
    if vals.size == 0:
        return -1.0, 1.0
    lo, hi = float(vals.min()), float(vals.max())
    pad = max(0.15 * (hi - lo), 0.25)
    return lo - pad, hi + pad


def render_kalman(series: dict[str, Any], title: str, path: str | Path) -> Path:
    """Kalman estimates vs truth, 3 x 3 panels (paper Fig. 13).

    Rows x, y, z (NED); columns position, velocity, acceleration. The y range
    follows the truth and the estimates once usable, so the start-up
    transient may leave the panel (the title says so).
    """
    fig = new_figure((12.5, 8.8), dict(left=0.065, right=0.985, top=0.915, bottom=0.1,
                                       wspace=0.3, hspace=0.12))
    axes = fig.subplots(3, 3, sharex=True)
    t, xt = series["t"], series["x_true"]
    te, xe, tid = series["t_est"], series["x_est"], series["track_id"]
    used = series["used_from"]
    settled = te >= used - 1e-9 if np.isfinite(used) else np.zeros(te.size, bool)
    cols = ("position (m)", "velocity (m/s)", "acceleration (m/s²)")
    comps = ("x", "y", "z")
    dots = ("", "\u0307", "\u0308")
    ids = list(dict.fromkeys(tid.tolist()))
    lines = [(series.get("detected", np.nan), "#777777", ":", "detected"),
             (used, "#2a9d3a", "--", "estimate used"),
             (series.get("sensor_exit", np.nan), "#b22222", "-.", "surface leaves sensor range")]
    for r in range(3):
        for c in range(3):
            ax = axes[r, c]
            k = 3 * c + r
            ax.plot(t, xt[:, k], color="k", lw=1.3, label="truth")
            for n, i in enumerate(ids):
                sel = tid == i
                ax.plot(te[sel], xe[sel, k], ".", ms=2.5,
                        color=(RUN_COLORS[n] if n < 2 else obstacle_color(n)),
                        label=f"estimate, track {i}")
            for when, col, ls, name in lines:
                if np.isfinite(when):
                    ax.axvline(when, color=col, lw=1.0, ls=ls, label=name)
            ax.set_ylim(*_robust_ylim(xt[:, k], xe[:, k], settled))
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{comps[r]}{dots[c]}ₑ {cols[c]}", fontsize=9)
    for c, name in enumerate(cols):
        axes[0, c].set_title(name.split(" (")[0], fontsize=11)
        axes[2, c].set_xlabel("time (s)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.suptitle(title + " (y range fitted to the truth and the usable estimates: the start-up "
                 "transient may be clipped)", fontsize=11)
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9,
               frameon=False, markerscale=4)
    return save(fig, path)


def render_cluster(series: dict[str, Any], title: str, path: str | Path,
                   marks: Sequence[EventMark] = ()) -> Path:
    """CL case, clusters and tracks on a collision course, aiming-point source (Fig. 21)."""
    fig = new_figure((11.0, 8.2), right_legend_margins(11.0, 3.0, left=0.11))
    ax_cl, ax_n, ax_src = fig.subplots(3, 1, sharex=True, height_ratios=(1.0, 1.0, 1.1))
    ax_cl.step(series["step_t"], series["cl_case"], where="post", color="k", lw=1.4)
    ax_cl.set_yticks(range(1, 7), CL_CASES)
    ax_cl.set_ylim(0.5, 6.5)
    ax_cl.set_ylabel("cluster case (Table 2)")
    ax_n.step(series["step_t"], series["n_clusters"], where="post", color="#777777", lw=1.2,
              label="clusters formed")
    ax_n.step(series["dec_t"], series["n_used"], where="post", color="#2a9d3a", lw=1.4,
              ls="--", label="usable tracks given to guidance")
    ax_n.step(series["dec_t"], series["n_threat"], where="post", color="#c7282d", lw=2.0,
              label="tracks on a collision course")
    top = int(max([1, *series["n_clusters"].tolist(), *series["n_used"].tolist()]))
    ax_n.set_yticks(range(0, top + 2))
    ax_n.set_ylim(-0.3, top + 1.3)
    ax_n.set_ylabel("count")
    ax_n.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    n_obs = series["threat_by_obstacle"].shape[1]
    src = series["source_obstacle"].astype(float)
    for j in range(n_obs):
        on = series["threat_by_obstacle"][:, j]
        y = np.where(on, j + 1, np.nan)
        ax_src.plot(series["dec_t"], y, "-", color=obstacle_color(j), lw=7, alpha=0.25,
                    solid_capstyle="butt",
                    label=f"track of obstacle {j + 1} on a collision course")
    ax_src.plot(series["dec_t"], src, "o", color="k", ms=3, label="aiming point taken from")
    ax_src.set_yticks(range(-1, n_obs + 1),
                      ["fallback", "goal", *[f"obstacle {j + 1}" for j in range(n_obs)]])
    ax_src.set_ylim(-1.5, n_obs + 0.5)
    ax_src.set_ylabel("aiming point")
    ax_src.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    for ax in (ax_cl, ax_n, ax_src):
        ax.grid(alpha=0.3)
    _event_lines([ax_cl, ax_n, ax_src], marks)
    ax_src.set_xlabel("time (s)")
    ax_cl.set_title(title, fontsize=12)
    return save(fig, path)

