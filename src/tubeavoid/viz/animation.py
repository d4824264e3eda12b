"""Animated top and side views of a run (GIF, Pillow writer).

Optional output of the reproduction (``run_reproduction(..., gif=True)``):
each frame shows the vehicle's path so far, the obstacles' spheres (truth)
with their safety margin, the commanded position (aiming point or goal) and
the time. NED world frame; the side view plots the altitude ``-z``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tubeavoid.sim.result import RunResult
from tubeavoid.viz.style import DPI, OBSTACLE_COLORS, RUN_COLORS, mpl

__all__ = ["frame_ticks", "animate_run"]


def frame_ticks(result: RunResult, step_s: float) -> np.ndarray:
    """Tick indices of the frames, one every ``step_s`` seconds, last tick included."""
    if step_s <= 0.0:
        raise ValueError(f"step_s must be positive, got {step_s}")
    every = max(1, int(round(step_s / result.dt)))
    ticks = np.arange(0, result.t.size, every)
    if ticks[-1] != result.t.size - 1:
        ticks = np.append(ticks, result.t.size - 1)
    return ticks


def animate_run(result: RunResult, path: str | Path, title: str, step_s: float = 0.1,
                fps: int = 10) -> Path:
    """Write a GIF of ``result``: top view (x-y) and side view (x-altitude).

    Parameters
    ----------
    result : RunResult
        The run.
    path : str or Path
        Output ``.gif``.
    title : str
        Figure title (the time is appended per frame).
    step_s : float
        Simulated time between frames, s.
    fps : int
        Frames per second of the GIF.

    Returns
    -------
    Path
    """
    mpl()
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    path = Path(path)
    pos = result.position * np.array([1.0, 1.0, -1.0])
    centres = result.obstacle_centers * np.array([1.0, 1.0, -1.0])
    desired = result.desired * np.array([1.0, 1.0, -1.0])
    radii, margin = result.radii, result.safety_margin_m
    ticks = frame_ticks(result, step_s)
    pts = np.concatenate([pos, desired, pos[:1] + [0.0, 0.0, 0.0]])
    lo, hi = pts.min(axis=0) - 6.0, pts.max(axis=0) + 6.0
    fig = Figure(figsize=(9.0, 6.6), dpi=DPI)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.9, bottom=0.09, hspace=0.25)
    top, side = fig.subplots(2, 1, sharex=True)
    views = ((top, 1), (side, 2))
    artists = []
    for ax, k in views:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim((hi[1], lo[1]) if k == 1 else (lo[2], hi[2]))
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        ax.plot(result.goal[0], -result.goal[2] if k == 2 else result.goal[1], "*",
                color="gold", mec="k", ms=14)
        (trail,) = ax.plot([], [], color=RUN_COLORS[0], lw=2.0)
        (uav,) = ax.plot([], [], "o", color=RUN_COLORS[0], mec="k", ms=7)
        (aim,) = ax.plot([], [], "x", color="k", ms=9, mew=2)
        circles = []
        for j, r in enumerate(radii):
            col = OBSTACLE_COLORS[j % len(OBSTACLE_COLORS)]
            body = Circle((np.nan, np.nan), r, color=col, alpha=0.35, lw=0)
            keep = Circle((np.nan, np.nan), r + margin, fill=False, ls="--", lw=0.8, color=col)
            ax.add_patch(body)
            ax.add_patch(keep)
            circles.append((body, keep))
        artists.append((k, trail, uav, aim, circles))
    top.set_ylabel("y, east (m)\n(top view)")
    side.set_ylabel("altitude −z (m)\n(side view)")
    side.set_xlabel("x, north (m)")
    head = fig.suptitle(title)

    def draw(i: int):
        n = int(ticks[i])
        out = [head]
        for k, trail, uav, aim, circles in artists:
            trail.set_data(pos[: n + 1, 0], pos[: n + 1, k])
            uav.set_data([pos[n, 0]], [pos[n, k]])
            aim.set_data([desired[n, 0]], [desired[n, k]])
            for j, (body, keep) in enumerate(circles):
                body.center = keep.center = (centres[n, j, 0], centres[n, j, k])
            out += [trail, uav, aim] + [c for pair in circles for c in pair]
        head.set_text(f"{title}   t = {result.t[n]:5.2f} s   (x: commanded position)")
        return out

    anim = FuncAnimation(fig, draw, frames=len(ticks), blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=80)
    return path
