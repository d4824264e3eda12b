"""Figures of docs/SCENES.md: a street with the ground, poles, a wall and a
moving sphere, flown by tube-safe; and one scan split into ground, static
parts and sphere tracks.

    PYTHONPATH=src python docs/figures/scenes_figure.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from tubeavoid.avoider import FLOOR_ID, STATIC_ID_BASE, Avoider  # noqa: E402
from tubeavoid.scenario import scenario_from_toml  # noqa: E402
from tubeavoid.sim import simulate  # noqa: E402
from tubeavoid.world.lidar import lidar_scan  # noqa: E402
from tubeavoid.world.static import Box, Cylinder  # noqa: E402

OUT = Path(__file__).parent
SCENE = """name = "street"
duration_s = 25.0
[uav]
position = [0.0, 0.0, 0.0]
goal = [30.0, 0.0, 0.0]
[world]
ground_z_m = 5.0
[[static]]
type = "cylinder"
base = [12.0, 0.3, 5.0]
radius = 0.3
height = 12.0
[[static]]
type = "cylinder"
base = [17.0, 5.5, 5.0]
radius = 0.25
height = 8.0
[[static]]
type = "box"
center = [22.0, -1.0, 0.0]
size = [0.5, 4.0, 10.0]
[[obstacles]]
radius = 1.0
position = [20.0, 14.0, -0.5]
velocity = [0.0, -3.0, 0.0]
"""
ALG = "tube-safe"
T_SCAN = 2.5  # s: the scan shown


def _draw_statics(ax, statics, view):
    for s in statics:
        if isinstance(s, Cylinder):
            if view == "top":
                ax.add_patch(Circle(s.base[:2], s.radius, color="k"))
            else:
                z0, z1 = s.z_range
                ax.add_patch(Polygon([[s.base[0] - s.radius, z0], [s.base[0] + s.radius, z0],
                                      [s.base[0] + s.radius, z1], [s.base[0] - s.radius, z1]],
                                     color="k"))
        elif isinstance(s, Box):
            if view == "top":
                ax.add_patch(Polygon(s.corners_xy(), color="k"))
            else:
                xs = s.corners_xy()[:, 0]
                z0, z1 = s.z_range
                ax.add_patch(Polygon([[xs.min(), z0], [xs.max(), z0], [xs.max(), z1],
                                      [xs.min(), z1]], color="k", alpha=0.8))


def main() -> None:
    scen = scenario_from_toml(SCENE)
    run = simulate(scen, ALG)
    s = run.summary()
    print(f"{ALG}: {run.outcome} at {run.goal_time_s} s, min separation {s['min_separation_m']} m"
          f" (static {s['static_min_separation_m']} m)")

    # Replay the scans up to T_SCAN through a fresh Avoider (deterministic: no noise).
    av = Avoider(scen.params, ALG)
    statics = scen.statics
    radii = run.radii
    every = scen.params.sim.sensor_every_ticks
    out = scan = None
    for k in range(0, int(round(T_SCAN / scen.params.sim.dt_s)) + 1, every):
        pos, vel = run.state[k, 0:3], run.state[k, 3:6]
        scan = lidar_scan(pos, run.obstacle_centers[k], radii, scen.params.sensor,
                          time_s=run.t[k], statics=statics)
        out = av.step(run.t[k], scan.points, pos, vel, scen.goal)
    pos = run.state[k, 0:3]
    ground = out.ground.mask
    pts = scan.points
    print(f"scan at {run.t[k]:.2f} s: {len(pts)} points, {ground.sum()} ground, "
          f"{out.static.n_clusters} static parts, {len(out.tracks.tracks)} tracks")

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    # Top view: the flight.
    ax = axes[0]
    _draw_statics(ax, statics[1:], "top")
    ax.plot(run.state[:, 0], run.state[:, 1], "b-", lw=1.5, label=f"{ALG} flight")
    c = run.obstacle_centers[:, 0]
    ax.plot(c[:, 0], c[:, 1], "r--", lw=1, label="moving sphere's centre")
    ax.plot([0, 30], [0, 0], ":", color="grey", lw=1, label="straight path")
    k_min = int(np.argmin(run.separation[:, 0]))
    ax.add_patch(Circle(c[k_min, :2], radii[0], color="r", alpha=0.3))
    ax.plot(*run.state[k_min, :2], "bo", ms=4)
    ax.set_title(f"Street, ground 5 m below: {ALG} reaches the goal at {run.goal_time_s:.2f} s\n"
                 f"separation: statics {s['static_min_separation_m']:.2f} m, sphere "
                 f"{float(run.separation.min()):.2f} m (closest approach marked)", fontsize=10)
    ax.set_xlabel("north x (m)")
    ax.set_ylabel("east y (m)")
    ax.set_aspect("equal")
    ax.set_xlim(-2, 32)
    ax.set_ylim(-10, 15)
    ax.invert_yaxis()
    ax.legend(loc="lower left", fontsize=8)

    # Side view of one scan: ground, static parts, sphere tracks.
    ax = axes[1]
    sub = np.flatnonzero(ground)[::25]
    ax.scatter(pts[sub, 0], pts[sub, 2], s=1, c="0.6", label=f"ground ({ground.sum()} points, "
               "1 in 25 shown)")
    cmap = plt.get_cmap("tab20")
    for j, (sph, part) in enumerate(zip(out.static.spheres, out.static.clusters, strict=True)):
        col = cmap(j % 20)
        ax.scatter(part[:, 0], part[:, 2], s=1, color=col)
        ax.add_patch(Circle((sph.center[0], sph.center[2]), sph.radius, fill=False, color=col,
                            lw=0.8))
    ax.plot([], [], "o", color=cmap(0), ms=3,
            label=f"{out.static.n_clusters} static parts (keep-out r_s <= 3.5 m)")
    for e, tid in zip(out.estimates, out.track_ids, strict=True):
        if tid >= STATIC_ID_BASE:
            continue
        if tid == FLOOR_ID:  # the floor as a sphere at rest: the decision was taken again
            ax.add_patch(Circle((e.position[0], e.position[2]), e.radius, fill=False, color="g",
                                ls=":", lw=1.2))
            ax.plot([], [], ":", color="g", label="floor sphere (decision taken again)")
            continue
        ax.add_patch(Circle((e.position[0], e.position[2]), e.radius, fill=False, color="r",
                            lw=1.5))
        ax.annotate(f"track {tid}, v = ({e.velocity[0]:.1f}, {e.velocity[1]:.1f}, "
                    f"{e.velocity[2]:.1f}) m/s", (e.position[0], e.position[2] - e.radius),
                    color="r", fontsize=8, ha="center", va="bottom")
    for tr in out.tracks.tracks:
        if not tr.usable:
            ax.add_patch(Circle((tr.x[0], tr.x[2]), tr.radius, fill=False, color="r", ls=":"))
    moving = np.isin(scan.hit_index, np.arange(len(radii)))
    ax.scatter(pts[moving, 0], pts[moving, 2], s=2, c="r", label="sphere points (tracked)")
    ax.plot(pos[0], pos[2], "b^", ms=8, label="vehicle")
    floor = out.ground
    xs = np.array([-5.0, 30.0])
    ax.plot(xs, floor.floor_z(xs, 0.0) - scen.params.floor_margin_m, "g--", lw=1,
            label="floor: fitted ground - 2 m margin")
    ax.set_title(f"The scan at {run.t[k]:.2f} s split into ground, static parts and tracks "
                 "(side view, y ignored)", fontsize=10)
    ax.set_xlabel("north x (m)")
    ax.set_ylabel("down z (m)")
    ax.set_aspect("equal")
    ax.set_xlim(-5, 30)
    ax.set_ylim(7, -10)
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "scenes_street.png", dpi=110)
    print("wrote", OUT / "scenes_street.png")


if __name__ == "__main__":
    main()
