"""World-frame pictures: 3-D trajectories, top and side views, the tube construction.

NED world frame; 3-D and side views plot the altitude ``-z`` (up) so that
"up" on the page is up in the world; top views look down with north to the
right and east downwards. Every ``render_*`` function takes series dicts of
:mod:`tubeavoid.viz.series` and writes a PNG.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tubeavoid.viz.style import (
    MARK_COLOR,
    RUN_COLORS,
    limits,
    mark_label,
    mpl,
    new_figure,
    obstacle_color,
    plot_coords,
    right_legend_margins,
    save,
    sphere_mesh,
)

__all__ = ["render_trajectory_3d", "render_trajectory_views", "render_construction"]


def _clip(path: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """NaN the points of ``path`` (K, 3) outside the box ``lim`` (2, 3)."""
    out = path.astype(float).copy()
    outside = np.any((out < lim[0]) | (out > lim[1]), axis=1)
    out[outside] = np.nan
    return out


def _scene_box(series: dict[str, Any], pad: float) -> np.ndarray:
    pts = [plot_coords(p) for p in series["paths"].values()]
    pts.append(plot_coords(series["goal"])[None, :])
    for _, _, centres, idx, _, _ in series["spheres"]:
        c = plot_coords(centres[idx])
        r = series["radii"][idx][:, None]
        pts.extend([c - r, c + r])
    return limits(np.concatenate(pts), pad)


def _sphere_styles(series: dict[str, Any]) -> list[tuple[str, str]]:
    """(sphere colour, vehicle-marker colour) per sphere instant.

    A sphere of an obstacle already drawn at an earlier instant is grey, so
    the instants can be told apart; the vehicle marker takes its run's colour.
    """
    drawn: set[int] = set()
    out = []
    for _, _, _, idx, _, ri in series["spheres"]:
        repeat = any(j in drawn for j in idx)
        drawn.update(idx)
        colour = "#8a8a8a" if repeat else (obstacle_color(idx[0]) if len(idx) == 1
                                          else "#8a8a8a")
        out.append((colour, RUN_COLORS[ri % 3]))
    return out


def render_trajectory_3d(
    series: dict[str, Any],
    title: str,
    path: str | Path,
    view: tuple[float, float] = (24.0, -62.0),
    pad_m: float = 2.0,
) -> Path:
    """3-D trajectories of the vehicle(s) and obstacles (paper Figs. 7, 16).

    Obstacle paths are drawn only inside the box that holds the vehicle paths
    and the drawn spheres (plus ``pad_m``), so that a long obstacle path does
    not squash the vehicle's.
    """
    mpl()
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    fig = new_figure((12.5, 6.6), {})
    ax = fig.add_axes((0.0, 0.0, 0.66, 0.94), projection="3d")
    box = _scene_box(series, pad_m)
    for i, (label, p) in enumerate(series["paths"].items()):
        q = plot_coords(p)
        ax.plot(q[:, 0], q[:, 1], q[:, 2], color=RUN_COLORS[i % 3], lw=2.2,
                ls="-" if i == 0 else "--", label=f"UAV, {label}")
    for j in range(series["obstacle_paths"].shape[1]):
        q = _clip(plot_coords(series["obstacle_paths"][:, j, :]), box)
        ax.plot(q[:, 0], q[:, 1], q[:, 2], color=obstacle_color(j), lw=1.4, ls=":",
                label=f"obstacle {j + 1} centre path")
    for (label, t, centres, idx, uav, _), (colour, ucol) in zip(
        series["spheres"], _sphere_styles(series), strict=True
    ):
        for j in idx:
            x, y, h = sphere_mesh(centres[j], float(series["radii"][j]))
            c = obstacle_color(j) if colour != "#8a8a8a" else colour
            ax.plot_wireframe(x, y, h, color=c, lw=0.5, alpha=0.55)
        q = plot_coords(uav)
        ax.scatter(*q, color=ucol, edgecolor="k", marker="o", s=50, depthshade=False, zorder=6)
        ax.plot([], [], color=colour, lw=1.0, marker="o", mfc=ucol, mec="k",
                label=f"{label} ({t:.2f} s): sphere, UAV")
    start, goal = plot_coords(series["start"]), plot_coords(series["goal"])
    ax.scatter(*start, color="k", marker="o", s=40, label="start")
    ax.scatter(*goal, color="gold", edgecolor="k", marker="*", s=220, label="goal", zorder=5)
    placed: list[np.ndarray] = []
    for m in series["marks"]:
        q = plot_coords(m.position)
        crowd = sum(1 for p in placed if np.linalg.norm(p - q) < 1.5)
        placed.append(q)
        ax.scatter(*q, color=MARK_COLOR, s=22, depthshade=False, zorder=6)
        ax.text(q[0] + 0.9 * crowd, q[1], q[2] + 0.8 + 1.1 * crowd, m.letter, fontsize=12,
                fontweight="bold", color=MARK_COLOR, zorder=7)
        ax.plot([], [], " ", label=mark_label(m))
    ax.set_xlim(*box[:, 0])
    ax.set_ylim(*box[:, 1])
    ax.set_zlim(*box[:, 2])
    ax.set_box_aspect(tuple(np.ptp(box, axis=0)), zoom=1.25)
    ax.invert_yaxis()  # east to the right seen from the south-west
    ax.set_xlabel("x, north (m)")
    ax.set_ylabel("y, east (m)")
    ax.set_zlabel("altitude −z (m, up)")
    ax.view_init(elev=view[0], azim=view[1])
    fig.suptitle(title, fontsize=12, x=0.02, y=0.98, ha="left")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.66, 0.93), fontsize=8.5,
               frameon=False)
    return save(fig, path)


def render_trajectory_views(series: dict[str, Any], title: str, path: str | Path,
                            pad_m: float = 2.0) -> Path:
    """Top view (x-y) and side view (x-altitude) of the trajectories."""
    mpl()
    from matplotlib.patches import Circle

    box = _scene_box(series, pad_m)
    x_span = box[1, 0] - box[0, 0]
    spans = [max(box[1, k] - box[0, k], 0.35 * x_span) for k in (1, 2)]
    # equal scales: size the panels so that 1 m is as long vertically as horizontally
    heights = [7.4 * sp / x_span for sp in spans]
    height = sum(heights) + 1.6
    fig = new_figure((12.8, height), right_legend_margins(
        12.8, 4.4, left=0.09, top=1.0 - 0.5 / height, bottom=0.6 / height, hspace=0.08))
    top, side = fig.subplots(2, 1, sharex=True, height_ratios=heights)
    margin = float(series.get("margin", 0.0))
    for i, (label, p) in enumerate(series["paths"].items()):
        q = plot_coords(p)
        kw = dict(color=RUN_COLORS[i % 3], lw=2.0, ls="-" if i == 0 else "--")
        top.plot(q[:, 0], q[:, 1], label=f"UAV, {label}", **kw)
        side.plot(q[:, 0], q[:, 2], **kw)
    for j in range(series["obstacle_paths"].shape[1]):
        q = _clip(plot_coords(series["obstacle_paths"][:, j, :]), box)
        kw = dict(color=obstacle_color(j), lw=1.2, ls=":")
        top.plot(q[:, 0], q[:, 1], label=f"obstacle {j + 1} centre path", **kw)
        side.plot(q[:, 0], q[:, 2], **kw)
    for (label, t, centres, idx, uav, _), (colour, ucol) in zip(
        series["spheres"], _sphere_styles(series), strict=True
    ):
        u = plot_coords(uav)
        for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
            ax.plot(u[a], u[b], "o", color=ucol, mec="k", ms=7, zorder=6)
        for j in idx:
            q = plot_coords(centres[j])
            r = float(series["radii"][j])
            c = obstacle_color(j) if colour != "#8a8a8a" else colour
            for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
                ax.add_patch(Circle((q[a], q[b]), r, color=c, alpha=0.3, lw=0))
                if margin > 0:
                    ax.add_patch(Circle((q[a], q[b]), r + margin, fill=False, ls="--", lw=0.7,
                                        color=c, alpha=0.8))
                ax.annotate(f"{t:.2f} s", (q[a], q[b]), fontsize=7, ha="center", va="center")
        top.plot([], [], "o", color=colour, alpha=0.6, ms=10, mec="none",
                 label=f"{label} ({t:.2f} s): sphere")
    run_labels = list(series["paths"])
    for ri in dict.fromkeys(sph[5] for sph in series["spheres"]):
        top.plot([], [], "o", color=RUN_COLORS[ri % 3], mec="k", ms=7,
                 label=f"UAV ({run_labels[ri]}) at those instants")
    if margin > 0:
        top.plot([], [], ls="--", lw=0.7, color="#666666",
                 label=f"radius + {margin:g} m safety margin")
    for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
        s, g = plot_coords(series["start"]), plot_coords(series["goal"])
        ax.plot(s[a], s[b], "ko", ms=6)
        ax.plot(g[a], g[b], "*", color="gold", mec="k", ms=15)
        placed: list[np.ndarray] = []
        for m in series["marks"]:
            q = plot_coords(m.position)
            crowd = sum(1 for p in placed if np.hypot(p[a] - q[a], p[b] - q[b]) < 1.0)
            placed.append(q)
            ax.plot(q[a], q[b], "o", color=MARK_COLOR, ms=4)
            ax.annotate(m.letter, (q[a], q[b]), xytext=(4 + 11 * crowd, 5),
                        textcoords="offset points", fontsize=11, fontweight="bold")
        ax.grid(alpha=0.3)
    for m in series["marks"]:
        top.plot([], [], " ", label=mark_label(m))
    top.set_xlim(*box[:, 0])
    for ax, k, flip in ((top, 1, True), (side, 2, False)):
        mid, span = 0.5 * (box[0, k] + box[1, k]), spans[k - 1]
        lo, hi = mid - 0.5 * span, mid + 0.5 * span
        ax.set_ylim((hi, lo) if flip else (lo, hi))  # top view looks down: east downwards
        ax.set_aspect("equal", adjustable="box")
    top.set_ylabel("y, east (m)\n(top view, looking down)")
    side.set_ylabel("altitude −z (m, up)\n(side view)")
    side.set_xlabel("x, north (m)")
    top.set_title(title, fontsize=12)
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return save(fig, path)


_PRUNED = "#a9a9a9"
_KEPT = "#17b3c9"


def render_construction(
    series: dict[str, Any],
    title: str,
    path: str | Path,
    paper_point: Sequence[float] | None = None,
    max_points: int = 30000,
    roi_pad_m: float = 4.0,
) -> Path:
    """Candidates, pruned and kept, the chosen aiming point (paper Figs. 14, 15, 23, 24).

    Left: 3-D view of all candidates; right: top view (x-y, looking down) and
    side view (x-altitude) zoomed on the vehicle, the chosen point and the
    current spheres (``roi_pad_m`` around them). Candidates beyond
    ``max_points`` are thinned for drawing (the legend gives full counts).
    """
    mpl()
    import mpl_toolkits.mplot3d  # noqa: F401
    from matplotlib.lines import Line2D

    fig = new_figure((13.5, 8.8), {})
    ax3 = fig.add_axes((0.0, 0.25, 0.52, 0.69), projection="3d")
    top = fig.add_axes((0.60, 0.625, 0.37, 0.3))
    side = fig.add_axes((0.60, 0.265, 0.37, 0.3))
    cand = plot_coords(series["candidates"])
    passed = series["passed"]
    chosen = plot_coords(series["chosen"])
    uav = plot_coords(series["uav_position"])
    vel = series["uav_velocity"] * np.array([1.0, 1.0, -1.0])
    goal = plot_coords(series["goal"])
    tube = series["algorithm"] == "tube"
    n = cand.shape[0]
    stride = max(1, int(np.ceil(n / max_points)))
    show = np.zeros(n, bool)
    show[::stride] = True
    size = 2.5 if tube else 28.0
    views = ((top, (0, 1)), (side, (0, 2)))
    handles = []
    rule = "its straight flight comes within r_s (eqs. 12-14)" if tube else \
        "a predicted sphere covers it within the short horizon"
    for mask, color, label in (
        (~passed, _PRUNED, f"pruned: {rule} ({int((~passed).sum())} of {n})"),
        (passed, _KEPT, f"kept: passes the check ({int(passed.sum())} of {n})"),
    ):
        sel = mask & show
        ax3.scatter(cand[sel, 0], cand[sel, 1], cand[sel, 2], s=size, color=color, alpha=0.6,
                    depthshade=False, linewidths=0)
        for ax, (a, b) in views:
            ax.scatter(cand[sel, a], cand[sel, b], s=size, color=color, alpha=0.6, linewidths=0)
        handles.append(Line2D([], [], ls="", marker="o", ms=6, color=color, label=label))
    roi = [uav[None], chosen[None], goal[None]]
    for j, tid in enumerate(series["track_ids"]):
        col = obstacle_color(j)
        p = plot_coords(series["paths"][j])
        r_s = float(series["est_radius"][j])
        c0 = plot_coords(series["est_position"][j])
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=col, lw=2.2)
        x, y, h = sphere_mesh(series["est_position"][j], r_s, 16)
        ax3.plot_wireframe(x, y, h, color=col, lw=0.4, alpha=0.4)
        for ax, (a, b) in views:
            ax.plot(p[:, a], p[:, b], color=col, lw=2.0)
            ax.add_patch(_circle((c0[a], c0[b]), r_s, col, "-"))
        roi += [c0[None] - r_s, c0[None] + r_s]
        handles.append(Line2D([], [], color=col, lw=2.2,
                              label=f"track {tid}: predicted centre 0-{series['path_t'][-1]:.1f} s"
                              f" (eq. 2), r_s = {r_s:.2f} m sphere now (solid)"))
        if np.isfinite(series["t1"][j]):
            c1 = plot_coords(series["t1_centres"][j])
            x, y, h = sphere_mesh(series["t1_centres"][j], r_s, 16)
            ax3.plot_wireframe(x, y, h, color=col, lw=0.5, alpha=0.7, linestyle="--")
            for ax, (a, b) in views:
                ax.add_patch(_circle((c1[a], c1[b]), r_s, col, "--"))
            roi += [c1[None] - r_s, c1[None] + r_s]
            handles.append(Line2D([], [], color=col, lw=0.8, ls="--",
                                  label=f"track {tid}: r_s sphere at t1 = +{series['t1'][j]:.2f} s"
                                  " (eq. 4)"))
    ax3.scatter(*uav, color="k", s=60, marker="o", depthshade=False)
    ax3.quiver(*uav, *vel, color="k", lw=1.5, arrow_length_ratio=0.15)
    ax3.scatter(*goal, color="gold", edgecolor="k", marker="*", s=200, depthshade=False)
    ax3.scatter(*chosen, color="#1f3fb4", edgecolor="k", marker="*", s=340, depthshade=False,
                zorder=10)
    fb = f", fallback: {series['fallback']}" if series["fallback"] else ""
    handles += [
        Line2D([], [], ls="", marker="o", color="k", ms=7, label="UAV now"),
        Line2D([], [], color="k", lw=1.5, label="UAV velocity (arrow = 1 s of flight)"),
        Line2D([], [], ls="", marker="*", color="gold", mec="k", ms=13, label="goal"),
        Line2D([], [], ls="", marker="*", color="#1f3fb4", mec="k", ms=16,
               label=f"chosen aiming point ({_fmt(series['chosen'])}){fb}"),
    ]
    if paper_point is not None:
        pp = plot_coords(np.asarray(paper_point, float))
        ax3.scatter(*pp, facecolor="none", edgecolor="m", marker="D", s=90, lw=2,
                    depthshade=False)
        handles.append(Line2D([], [], ls="", marker="D", mfc="none", mec="m", mew=2, ms=8,
                              label=f"paper's aiming point ({_fmt(paper_point)})"))
        roi.append(pp[None])
    for ax, (a, b) in views:
        ax.plot(uav[a], uav[b], "ko", ms=7)
        ax.annotate("", (uav[a] + vel[a], uav[b] + vel[b]), (uav[a], uav[b]),
                    arrowprops=dict(arrowstyle="->", lw=1.5))
        ax.plot([uav[a], chosen[a]], [uav[b], chosen[b]], color="#1f3fb4", lw=1.0, ls="--")
        ax.plot(chosen[a], chosen[b], "*", color="#1f3fb4", mec="k", ms=18, zorder=10)
        ax.plot(goal[a], goal[b], "*", color="gold", mec="k", ms=13)
        if paper_point is not None:
            ax.plot(pp[a], pp[b], "D", mfc="none", mec="m", ms=9, mew=2)
        ax.grid(alpha=0.3)
    box = limits(np.concatenate(roi), roi_pad_m)
    for ax, k, flip in ((top, 1, True), (side, 2, False)):
        ax.set_xlim(*box[:, 0])
        lo, hi = box[0, k], box[1, k]
        ax.set_ylim((hi, lo) if flip else (lo, hi))
        ax.set_aspect("equal", adjustable="box")
    top.set_xlabel("x, north (m)")
    top.set_ylabel("y, east (m)\n(top view, looking down)")
    side.set_xlabel("x, north (m)")
    side.set_ylabel("altitude −z (m, up)\n(side view)")
    top.set_title("zoom on the vehicle and the chosen point", fontsize=10)
    pts = np.concatenate([cand, uav[None], chosen[None], goal[None]])
    b3 = limits(pts, 1.0)
    ax3.set_xlim(*b3[:, 0])
    ax3.set_ylim(*b3[:, 1])
    ax3.set_zlim(*b3[:, 2])
    ax3.set_box_aspect(tuple(np.ptp(b3, axis=0)), zoom=1.1)
    ax3.invert_yaxis()
    ax3.set_xlabel("x, north (m)")
    ax3.set_ylabel("y, east (m)")
    ax3.set_zlabel("altitude −z (m, up)")
    ax3.view_init(elev=20, azim=-65)
    ax3.set_title("all candidates", fontsize=10)
    if not series.get("matches_log", True):
        title += "\nWARNING: the recomputed aiming point differs from the logged one"
    fig.suptitle(title, fontsize=12, y=0.985)
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=8.5, frameon=False)
    return save(fig, path)


def _circle(xy: tuple[float, float], r: float, color: str, ls: str) -> Any:
    from matplotlib.patches import Circle

    return Circle(xy, r, fill=False, color=color, ls=ls, lw=1.0)


def _fmt(p: Sequence[float]) -> str:
    return ", ".join(f"{round(float(v), 1) + 0.0:.1f}" for v in p)
