"""Interactive 3-D replay of a run: one self-contained HTML file (plotly, offline).

The page holds plotly.js inlined (no network, no server: plotly's gl3d partial
bundle vendored in ``viz/vendor``, else the ``plotly`` package's full bundle,
see :func:`plotly_bundle`) and one plotly figure with two panels:

- a 3-D scene in the NED world frame drawn with the altitude ``-z`` up
  (display axes: north ``x``, east ``y`` drawn reversed so that the view is
  not mirrored, altitude ``-z``, titled "N (m)", "E (m)", "alt (m)"; metres,
  equal scale, one tick step on the three axes): the vehicle's path and its
  position now, each obstacle's true sphere and its ``r_s`` sphere (radius +
  safety margin; centred on the track estimate with the estimated radius
  when a track of that obstacle is live, else on the truth and drawn grey),
  the track estimates (black: usable, grey: not yet), the current scan's
  LiDAR points, the candidates of the current guidance decision (kept and
  pruned, as logged by the run) and its aiming point, and the goal; with a
  static world (``[world] ground_z_m``, ``[[static]]``, docs/SCENES.md), the
  ground, the cylinders and the boxes, which do not move and are drawn once
  (not in the frames), and the scan's points split by what they hit;
- the separation (vehicle centre to obstacle surface) against time, and with
  a static world the logged separation to it (``static world``: the ground,
  poles and boxes, the nearest at each tick), with a cursor at the current
  time, the safety margin and body radius lines, and
  the event markers of :func:`tubeavoid.sim.events.extract_events` (the same
  extraction as ``REPRODUCTION.md``).

A time slider and play buttons (0.5x, 1x real time, 4x) drive both panels; the
3-D view rotates freely and keeps its camera while playing.

Decimation (what a frame holds):

- frames: one every ``1 / frame_rate_hz`` s of simulated time (10 Hz by
  default, the last tick always included); at most ``max_frames`` frames, the
  step growing for long runs;
- LiDAR points: the run does not log them, so the scan in force at each frame
  (the last one at or before the frame time) is regenerated with
  :func:`tubeavoid.world.lidar_scan` from the logged vehicle position and
  obstacle centres at the scan tick and the run's static world (the
  simulator's own call), without range noise, per-point dropout or clutter
  (those draw random numbers the log does not hold). For a noise-free run
  this is exactly the scan the vehicle saw, ground and wall returns and
  occlusion included; the page states how many regenerated scans match the
  logged per-obstacle point counts and number of points. A scan lost to
  whole-scan dropout is drawn as no points. At most ``max_scan_points``
  points per scan: every ``ceil(n / max_scan_points)``-th point in ray order,
  which keeps the angular coverage. With statics the points are three traces
  by hit code (:mod:`tubeavoid.world.static`): the ground (-2) and the other
  statics (<= -3) each up to a third of the budget, the spheres (>= 0) the
  rest, each thinned the same way (:func:`split_scan_points`): a ground can
  hold 95 % of a scan's points, and would leave the spheres a few points;
- static world: a run does not store its primitives, so they are given
  (``statics=``, e.g. ``Scenario.statics``) or looked up from the run's
  source and kept only if they reproduce its logged ``static_separation``
  (:func:`scenario_statics`). At most three mesh traces whatever their
  number, as for the spheres: the ground as the plane's convex polygon inside
  the scene box (a quad when flat, tilted by a slope, cut where a slope leaves
  the box: :func:`ground_polygon`; translucent), every cylinder a
  ``CYLINDER_SIDES``-sided prism with its caps in one mesh
  (:func:`cylinder_mesh`), every box its 8 yawed corners and 12 triangles in
  another (:func:`box_mesh`; half see-through, a wall in front must not hide
  the flight). The scene box (:func:`_scene_box`) frames the flight: it takes
  in the ground below each frame's position and the part of each cylinder or
  box within the sensor range of one, never the whole plane or a long wall,
  and plotly clips what leaves it. A run without statics builds the same
  figure as before they existed;
- spheres: a latitude/longitude mesh of ``SPHERE_LON x SPHERE_LAT`` cells;
  coordinates are rounded to 1 cm. All true spheres are one mesh trace and
  all ``r_s`` spheres another (the colour of each obstacle's block of
  vertices set by an integer intensity), so that the page builds two WebGL
  meshes whatever the number of obstacles;
- candidates: the run logs at most
  :data:`tubeavoid.sim.loop.CANDIDATES_PER_DECISION` (400) per decision,
  every k-th in generation order plus the chosen one, each with the law's own
  pruning verdict (tube and cone; :func:`tubeavoid.sim.simulate`); of those,
  at most ``max_candidates`` are drawn per decision, the pruned ones up to
  half of that and the kept ones filling the rest, each group thinned to
  every k-th in logged order;
- obstacles: all of them up to ``max_obstacles``, else the ``max_obstacles``
  with the smallest minimum separation (scenario order kept);
- the separation curves: at most about 2000 samples per obstacle, the tick of
  each minimum kept.

Size and speed (``benchmarks/bench_replay.py``): a Sim II replay (10.3 s, 105
frames, 22 traces) is about 3.9 MB; an urban encounter's (not in the benchmark:
tube-safe, 12.7 s, 129 frames, 5 cylinders and 3 boxes on a ground) 4.74 MB and
28 traces (4.56 MB and 22 before the static world was drawn, 4.72 MB and 27
before its separation curve); its scans, about
89,000 points each with the ground, make it 2 to 3 s to build (0.8 s without).
What a replay's cold open costs in headless Chromium (software WebGL) is
plotly.js's parse (the partial bundle takes about 40 % of the full one's time),
the scene's WebGL set-up (shader programs, and the 3-D tick labels and axis
titles, which plotly turns into triangles one distinct string at a time, at a
cost growing with its length) and plotly's SVG legend (it measures every
entry); the frames themselves (JSON, 2 MB) parse in tens of milliseconds. Hence
the two sphere meshes (and at most three static ones), the short axis titles,
the shared tick step, a single marker symbol (each 3-D marker symbol is also a
glyph to triangulate) and legends written as HTML beside the plot (a click on
an entry hides or shows its traces, as in plotly's).

The page reads ``#frame=N`` from its URL at load and starts at frame ``N``. It
records uncaught errors and ``console.error``/``console.warn`` calls, and
writes its state (frames, traces, current frame, errors, load time) as JSON
into ``<pre id="replay-status">`` for tests and headless checks.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tubeavoid.params import LidarParams
from tubeavoid.sim.events import Event, extract_events
from tubeavoid.sim.result import RunResult
from tubeavoid.viz.animation import frame_ticks
from tubeavoid.viz.style import OBSTACLE_COLORS, RUN_COLORS
from tubeavoid.world.static import Box, Cylinder, GroundPlane, StaticPrimitive

__all__ = [
    "FRAME_RATE_HZ",
    "MAX_FRAMES",
    "MAX_SCAN_POINTS",
    "MAX_OBSTACLES",
    "MAX_CANDIDATES",
    "SPHERE_LON",
    "SPHERE_LAT",
    "EVENT_MARKERS",
    "ReplayInfo",
    "replay_ticks",
    "shown_obstacles",
    "unit_sphere",
    "scenario_lidar",
    "scenario_statics",
    "regenerate_scans",
    "split_scan_points",
    "cylinder_mesh",
    "box_mesh",
    "ground_polygon",
    "CYLINDER_SIDES",
    "decimate_points",
    "decimate_candidates",
    "decision_candidates",
    "build_replay",
    "replay_html",
    "write_replay",
    "write_index_html",
    "plotly_bundle",
    "PLOTLY_GL3D_BUNDLE",
]

FRAME_RATE_HZ = 10.0
"""Frames per simulated second (a Sim II run: about 110 frames)."""

MAX_FRAMES = 600
"""Upper bound on the frames of one replay (long runs get a longer step)."""

MAX_SCAN_POINTS = 300
"""Upper bound on the LiDAR points drawn per scan."""

MAX_OBSTACLES = 12
"""Upper bound on the obstacles drawn (the closest approaches are kept)."""

MAX_CANDIDATES = 400
"""Upper bound on the candidates drawn per decision (the tube samples thousands)."""

SPHERE_LON, SPHERE_LAT = 16, 9
"""Longitude and latitude cells of the sphere meshes (128 + 2 vertices)."""

EVENT_MARKERS = {
    "detected": ("circle-open", "detected"),
    "estimate_used": ("square", "estimate used"),
    "min_separation": ("star", "min separation"),
}
"""Obstacle events drawn on the separation curves: key -> (marker symbol, label)."""

VEHICLE_EVENTS = {
    "avoid_start": "avoid start",
    "avoid_end": "avoid end",
    "goal": "goal",
    "collision": "collision",
}
"""Vehicle-level events drawn as vertical lines on the separation plot: key -> label."""

_NED_TO_PLOT = np.array([1.0, 1.0, -1.0])  # (north, east, down) -> (north, east, altitude)
_CM = 2  # decimals of the coordinates written, m


@dataclass(frozen=True)
class ReplayInfo:
    """What :func:`write_replay` wrote.

    Attributes
    ----------
    path : Path
        The HTML file.
    size_bytes : int
        Its size, bytes.
    n_frames : int
        Animation frames.
    n_traces : int
        Traces of the figure (static and animated).
    trace_names : tuple of str
        Name of each trace, in figure order.
    animated : tuple of int
        Indices of the traces each frame updates.
    frame_times : ndarray
        Simulated time of each frame, s.
    obstacles : tuple of int
        Obstacle indices drawn (scenario order).
    scans_checked : int
        Regenerated scans compared with the logged per-obstacle point counts.
    scans_matching : int
        How many of them matched exactly.
    """

    path: Path
    size_bytes: int
    n_frames: int
    n_traces: int
    trace_names: tuple[str, ...]
    animated: tuple[int, ...]
    frame_times: np.ndarray
    obstacles: tuple[int, ...]
    scans_checked: int
    scans_matching: int


# ---------------------------------------------------------------- sampling
def replay_ticks(
    result: RunResult, frame_rate_hz: float = FRAME_RATE_HZ, max_frames: int = MAX_FRAMES
) -> np.ndarray:
    """Tick indices of the frames: every ``1 / frame_rate_hz`` s, at most ``max_frames``.

    Parameters
    ----------
    result : RunResult
    frame_rate_hz : float
        Frames per simulated second (> 0).
    max_frames : int
        Upper bound on the number of frames (>= 2).

    Returns
    -------
    ndarray of int
        Increasing tick indices, first 0 and last the final tick.
    """
    if not frame_rate_hz > 0.0:
        raise ValueError(f"frame_rate_hz must be positive, got {frame_rate_hz}")
    if max_frames < 2:
        raise ValueError(f"max_frames must be at least 2, got {max_frames}")
    last = result.t.size - 1
    if last <= 0:
        return np.zeros(1, dtype=int)
    every = max(1, int(round(1.0 / (frame_rate_hz * result.dt))))
    if math.ceil(last / every) + 1 > max_frames:
        every = math.ceil(last / (max_frames - 1))
    return frame_ticks(result, every * result.dt)


def shown_obstacles(result: RunResult, max_obstacles: int = MAX_OBSTACLES) -> np.ndarray:
    """Obstacles drawn: all when few, else those with the smallest minimum separation.

    Returns
    -------
    ndarray of int
        Obstacle indices in scenario order.
    """
    n = len(result.radii)
    if n <= max_obstacles:
        return np.arange(n)
    closest = np.argsort(result.separation.min(axis=0), kind="stable")[:max_obstacles]
    return np.sort(closest)


def unit_sphere(n_lon: int = SPHERE_LON, n_lat: int = SPHERE_LAT) -> tuple[np.ndarray, np.ndarray]:
    """Latitude/longitude triangle mesh of the unit sphere.

    Returns
    -------
    vertices : ndarray, shape (V, 3)
        Unit vectors; V = n_lon (n_lat - 1) + 2 (the two poles last).
    faces : ndarray, shape (F, 3), int
        Vertex indices of each triangle, outward-facing; F = 2 n_lon (n_lat - 1).
    """
    if n_lon < 3 or n_lat < 2:
        raise ValueError("a sphere mesh needs n_lon >= 3 and n_lat >= 2")
    theta = np.pi * np.arange(1, n_lat) / n_lat  # polar angle of the rings
    phi = 2.0 * np.pi * np.arange(n_lon) / n_lon
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack(
        [st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, (n_lat - 1, n_lon))], axis=2
    ).reshape(-1, 3)
    vertices = np.vstack([ring, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    north, south = len(ring), len(ring) + 1
    faces = []
    for j in range(n_lon):
        jn = (j + 1) % n_lon
        faces.append((north, j, jn))
        last = (n_lat - 2) * n_lon
        faces.append((south, last + jn, last + j))
        for i in range(n_lat - 2):
            a, b = i * n_lon + j, i * n_lon + jn
            c, d = a + n_lon, b + n_lon
            faces.extend([(a, c, b), (b, c, d)])
    return vertices, np.array(faces, dtype=int)


def scenario_lidar(result: RunResult) -> LidarParams:
    """The LiDAR parameters of the run's scenario, noise-free.

    Loaded from ``result.meta["source"]`` (``packaged:NAME`` or a TOML path)
    when it still loads and has the run's sensor range; else the default
    :class:`LidarParams` with the run's range.
    """
    from tubeavoid.scenario import ScenarioError, load_scenario

    source = str(result.meta.get("source", ""))
    name = source.removeprefix("packaged:") if source else result.scenario
    params = LidarParams(range_m=result.sensor_range_m)
    try:
        loaded = load_scenario(name).params.sensor
    except (ScenarioError, OSError, ValueError):
        loaded = None
    if loaded is not None and loaded.range_m == result.sensor_range_m:
        params = loaded
    return replace(params, range_noise_std_m=0.0, dropout_prob=0.0)


def decimate_points(points: np.ndarray, max_points: int = MAX_SCAN_POINTS) -> np.ndarray:
    """Every ``ceil(n / max_points)``-th point (ray order): at most ``max_points`` rows."""
    n = len(points)
    if max_points <= 0:
        return points[:0]
    if n <= max_points:
        return points
    return points[:: math.ceil(n / max_points)]


def decimate_candidates(
    points: np.ndarray, kept: np.ndarray, max_candidates: int = MAX_CANDIDATES
) -> tuple[np.ndarray, np.ndarray]:
    """Kept and pruned candidates to draw: at most ``max_candidates`` in all.

    The pruned ones get up to half of the budget, the kept ones the rest; each
    group is thinned with :func:`decimate_points` (every k-th, logged order).

    Returns
    -------
    kept_points, pruned_points : ndarray, shape (n, 3)
    """
    kept = np.asarray(kept, dtype=bool)
    pruned = decimate_points(points[~kept], max_candidates // 2)
    return decimate_points(points[kept], max_candidates - len(pruned)), pruned


def scenario_statics(result: RunResult) -> tuple[StaticPrimitive, ...] | None:
    """The static world of the run's scenario (ground, cylinders, boxes), when found.

    A run does not store its statics (:class:`RunResult` logs only
    ``static_separation``, the vehicle's distance to them at every tick), so
    they are loaded, as :func:`scenario_lidar` loads the sensor, from
    ``result.meta["source"]`` (``packaged:NAME`` or a TOML path), and kept
    only when they reproduce the logged ``static_separation`` at every tick
    (within 1e-9 m).

    Returns
    -------
    tuple or None
        ``()`` for a run without statics; the statics in scenario order (as
        ``Scenario.statics``, whose order the LiDAR hit codes follow); None
        when the run had statics but they could not be found (the source no
        longer loads, or holds another static world).
    """
    from tubeavoid.scenario import ScenarioError, load_scenario
    from tubeavoid.world.static import any_moving, static_separation, statics_at

    logged = np.asarray(result.static_separation, dtype=float)
    if logged.size == 0:
        return ()
    source = str(result.meta.get("source", ""))
    name = source.removeprefix("packaged:") if source else result.scenario
    try:
        statics = tuple(load_scenario(name).statics)
    except (ScenarioError, OSError, ValueError):
        return None
    if not statics or logged.size > result.t.size:
        return None
    moving = any_moving(statics)
    again = np.array([static_separation(p, statics_at(statics, t) if moving else statics)
                      for p, t in zip(result.position[: logged.size], result.t, strict=False)])
    return statics if np.allclose(again, logged, rtol=0.0, atol=1e-9) else None


def regenerate_scans(
    result: RunResult,
    scan_indices: np.ndarray,
    lidar: LidarParams,
    statics: Sequence[StaticPrimitive] | None = None,
    *,
    return_hits: bool = False,
) -> tuple:
    """Regenerate the LiDAR points of some scans, noise-free, from the logged state.

    The call is the simulator's (:func:`tubeavoid.sim.simulate`):
    ``lidar_scan(position, centres, radii, lidar, time_s=t, statics=statics)``
    with the run's static world, so that the ground and static structure
    return points and occlude what lies behind them.

    Parameters
    ----------
    result : RunResult
    scan_indices : array_like of int
        Scan rows (into ``result.scan_t``) to regenerate.
    lidar : LidarParams
        Sensor parameters; noise and dropout must be zero.
    statics : sequence of GroundPlane, Cylinder or Box, optional
        The run's static world (``Scenario.statics``, in that order); None or
        empty: spheres only.
    return_hits : bool
        Also return each scan's ``hit_index`` (sphere index, or the negative
        codes of :mod:`tubeavoid.world.static`).

    Returns
    -------
    points : dict
        Scan index -> (N, 3) points, NED, m (ray order).
    matching : int
        Scans whose per-obstacle point counts equal the logged
        ``scan_points_per_obstacle`` row and whose number of points (spheres,
        ground and statics; no clutter) equals the logged ``scan_n_points``.
    hits : dict
        Only with ``return_hits``: scan index -> (N,) int hit codes.
    """
    from tubeavoid.world.lidar import lidar_scan
    from tubeavoid.world.static import any_moving, statics_at

    if lidar.range_noise_std_m or lidar.dropout_prob:
        raise ValueError("regenerate_scans needs a noise-free LidarParams")
    statics = tuple(statics) if statics else None  # as the loop: None keeps spheres only
    moving = any_moving(statics)  # a moving box is placed at the scan's tick, as in the loop
    out: dict[int, np.ndarray] = {}
    hits: dict[int, np.ndarray] = {}
    matching = 0
    n_obs = len(result.radii)
    for s in np.unique(np.asarray(scan_indices, dtype=int)):
        k = int(np.clip(round(result.scan_t[s] / result.dt), 0, result.t.size - 1))
        t_scan = float(result.scan_t[s])
        scan = lidar_scan(result.position[k], result.obstacle_centers[k], result.radii, lidar,
                          time_s=t_scan,
                          statics=statics_at(statics, result.t[k]) if moving else statics)
        counts = np.bincount(scan.hit_index[scan.hit_index >= 0], minlength=n_obs)[:n_obs]
        matching += int(np.array_equal(counts, result.scan_points_per_obstacle[s])
                        and len(scan.points) == int(result.scan_n_points[s]))
        out[int(s)] = scan.points
        hits[int(s)] = scan.hit_index
    return (out, matching, hits) if return_hits else (out, matching)


def split_scan_points(
    points: np.ndarray, hit_index: np.ndarray, max_points: int = MAX_SCAN_POINTS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points of one scan to draw, by what they hit: spheres, structure, ground.

    The ground (hit code -2) and the other statics (codes ``<= -3``) each get
    up to a third of ``max_points``, the sphere points (codes ``>= 0``) the
    rest; each group is thinned with :func:`decimate_points` (every k-th, ray
    order). Clutter (-1) is never regenerated.

    Returns
    -------
    spheres, structure, ground : ndarray, shape (n, 3)
        NED, m; at most ``max_points`` rows in all.
    """
    from tubeavoid.world.static import GROUND_HIT

    hit = np.asarray(hit_index)
    ground = decimate_points(points[hit == GROUND_HIT], max_points // 3)
    structure = decimate_points(points[hit <= -3], max_points // 3)
    spheres = decimate_points(points[hit >= 0], max_points - len(ground) - len(structure))
    return spheres, structure, ground


# ------------------------------------------------------- static world meshes
CYLINDER_SIDES = 16
"""Sides of the polygonal prism drawn for a cylinder."""


def cylinder_mesh(cyl: Cylinder, n_sides: int = CYLINDER_SIDES) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a vertical cylinder: a prism of ``n_sides`` sides with its caps.

    Returns
    -------
    vertices : ndarray, shape (2 n_sides + 2, 3)
        NED, m: the bottom ring (on the base, z = base z), the top ring
        (``height`` above), then the bottom and the top cap centres. The ring
        vertices lie on the cylinder's side.
    faces : ndarray, shape (4 n_sides, 3), int
    """
    phi = 2.0 * np.pi * np.arange(n_sides) / n_sides
    bx, by, bz = cyl.base
    z_top, z_bot = cyl.z_range
    ring = np.column_stack([bx + cyl.radius * np.cos(phi), by + cyl.radius * np.sin(phi)])
    vertices = np.vstack([np.column_stack([ring, np.full(n_sides, z_bot)]),
                          np.column_stack([ring, np.full(n_sides, z_top)]),
                          [[bx, by, z_bot], [bx, by, z_top]]])
    j = np.arange(n_sides)
    jn = (j + 1) % n_sides
    bot_c, top_c = 2 * n_sides, 2 * n_sides + 1
    faces = np.vstack([np.column_stack([j, jn, j + n_sides]),
                       np.column_stack([jn, jn + n_sides, j + n_sides]),
                       np.column_stack([np.full(n_sides, bot_c), jn, j]),
                       np.column_stack([np.full(n_sides, top_c), j + n_sides, jn + n_sides])])
    return vertices, faces


_BOX_FACES = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6],  # top, bottom (NED z)
                       [0, 4, 5], [0, 5, 1], [1, 5, 6], [1, 6, 2],
                       [2, 6, 7], [2, 7, 3], [3, 7, 4], [3, 4, 0]])


def box_mesh(box: Box) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a yawed box: its 8 corners and 12 triangles.

    Returns
    -------
    vertices : ndarray, shape (8, 3)
        NED, m: the footprint corners (:meth:`Box.corners_xy`) at the top
        (smaller z), then the same four at the bottom.
    faces : ndarray, shape (12, 3), int
    """
    xy = box.corners_xy()
    z_top, z_bot = box.z_range
    vertices = np.vstack([np.column_stack([xy, np.full(4, z_top)]),
                          np.column_stack([xy, np.full(4, z_bot)])])
    return vertices, _BOX_FACES.copy()


def ground_polygon(ground: GroundPlane, lo_ned: np.ndarray, hi_ned: np.ndarray) -> np.ndarray:
    """The part of the ground plane inside an axis-aligned box, as a convex polygon.

    Parameters
    ----------
    ground : GroundPlane
    lo_ned, hi_ned : array_like, shape (3,)
        Box corners, NED, m (``lo <= hi`` on every axis).

    Returns
    -------
    ndarray, shape (V, 3)
        Polygon vertices in order (NED, m), on the plane and inside the box:
        the box's horizontal rectangle clipped to ``lo_z <= z(x, y) <= hi_z``
        (a flat ground gives the rectangle, a slope tilts and may cut it);
        ``V = 0`` when the plane misses the box.
    """
    lo, hi = np.asarray(lo_ned, dtype=float), np.asarray(hi_ned, dtype=float)
    poly = [np.array(v) for v in ((lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1]))]

    def z_of(v: np.ndarray) -> float:
        return float(ground.height_at(v[0], v[1]))

    # Sutherland-Hodgman against the two half-planes z >= lo_z and z <= hi_z (z linear in x, y)
    for inside in (lambda v: z_of(v) - lo[2], lambda v: hi[2] - z_of(v)):
        out = []
        for n, a in enumerate(poly):
            b = poly[(n + 1) % len(poly)]
            fa, fb = inside(a), inside(b)
            if fa >= 0.0:
                out.append(a)
            if (fa >= 0.0) != (fb >= 0.0):
                out.append(a + (b - a) * (fa / (fa - fb)))
        poly = out
        if not poly:
            return np.zeros((0, 3))
    xy = np.array(poly)
    z = np.clip(ground.height_at(xy[:, 0], xy[:, 1]), lo[2], hi[2])  # rounding only
    return np.column_stack([xy, z])


def decision_candidates(result: RunResult, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Candidates of decision ``g`` and their kept flags (empty when not logged).

    Returns
    -------
    points : ndarray, shape (C, 3)
        Candidate points, NED, m.
    kept : ndarray, shape (C,), bool
        True for a candidate that passed the pruning check.

    Raises
    ------
    ValueError
        The candidate arrays are inconsistent with the decisions.
    """
    off = np.asarray(result.dec_cand_offsets)
    if off.size == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    n_dec = result.dec_t.size
    pts, kept = np.asarray(result.dec_cand_points), np.asarray(result.dec_cand_kept, dtype=bool)
    if off.size != n_dec + 1 or off[0] != 0 or off[-1] != len(pts) or len(kept) != len(pts):
        raise ValueError(
            f"dec_cand_offsets ({off.size} entries, last {off[-1]}) do not fit {n_dec} "
            f"decisions and {len(pts)} candidates ({len(kept)} kept flags)"
        )
    if np.any(np.diff(off) < 0):
        raise ValueError("dec_cand_offsets must be non-decreasing")
    lo, hi = int(off[g]), int(off[g + 1])
    return pts[lo:hi], kept[lo:hi]


# ------------------------------------------------------------------ figure
def _num(a: np.ndarray) -> list:
    """Rounded coordinates as a JSON list, NaN as null (a gap for plotly)."""
    a = np.round(np.asarray(a, dtype=float), _CM)
    return [None if not math.isfinite(v) else v for v in a.tolist()]


def _xyz(points_ned: np.ndarray) -> dict[str, list]:
    p = np.asarray(points_ned, dtype=float).reshape(-1, 3) * _NED_TO_PLOT
    return {"x": _num(p[:, 0]), "y": _num(p[:, 1]), "z": _num(p[:, 2])}


def _last_at_or_before(times: np.ndarray, t: float) -> int:
    """Index of the last entry of sorted ``times`` at or before ``t`` (-1: none)."""
    return int(np.searchsorted(times, t + 1e-9, side="right")) - 1


def _rs_sphere(result: RunResult, j: int, k: int, step: int, rows: np.ndarray) -> tuple:
    """Centre (NED), radius, from a track (bool) and label of obstacle j's r_s sphere at tick k."""
    margin = result.safety_margin_m
    if step >= 0 and rows.size:
        mine = rows[result.track_truth_index[rows] == j]
        if mine.size:
            usable = mine[result.track_usable[mine].astype(bool)]
            pick = (usable if usable.size else mine)
            r = pick[np.argmin(result.track_id[pick])]
            rad = float(result.track_radius[r]) + margin
            state = "usable" if result.track_usable[r] else "not yet usable"
            return (result.track_x[r, 0:3], rad, True,
                    f"r_s = {rad:.2f} m from track {int(result.track_id[r])} ({state})")
    rad = float(result.radii[j]) + margin
    return (result.obstacle_centers[k, j], rad, False, f"r_s = {rad:.2f} m from truth (no track)")


def _status_line(result: RunResult, t: float, k: int, step: int, g: int,
                 kept: np.ndarray, n_cand: int, n_pruned: int) -> str:
    """The page title at one frame: the state, and a second line on the candidates."""
    parts = [f"<b>{result.scenario} / {result.algorithm}</b>", f"t = {t:.2f} s"]
    if result.separation.shape[1]:
        parts.append(f"separation {float(result.separation[k].min()):.2f} m")
    if step >= 0 and result.step_cl_case.size:
        parts.append(str(result.step_cl_case[step]))
    detail = []
    if g >= 0:
        if result.dec_avoid[g]:
            src = int(result.dec_source_track[g])
            what = f"avoiding (aim from track {src})" if src >= 0 else "avoiding"
            fb = str(result.dec_fallback[g])
            if fb:
                what += f", fallback {fb}"
            parts.append(what)
            n_all = int(result.dec_n_candidates[g])
            if src >= 0:  # the aiming point is a candidate
                detail.append(f"{n_all} candidates, {int(result.dec_n_pruned[g])} rejected "
                              "before the chosen one")
            elif n_all:
                detail.append(f"{n_all} candidates, none chosen")
            if kept.size:
                n_kept = int(np.count_nonzero(kept))
                detail.append(f"{kept.size} logged with their verdicts: {n_kept} kept, "
                              f"{kept.size - n_kept} pruned; {n_cand} drawn "
                              f"({n_pruned} of them pruned)")
        else:
            parts.append("flying to the goal")
    if result.collision_time_s is not None and t >= result.collision_time_s - 1e-9:
        parts.append("<b>collision</b>")
    if result.goal_time_s is not None and t >= result.goal_time_s - 1e-9:
        parts.append("goal reached")
    line = " · ".join(parts)
    return line + ("<br><span style='font-size:12px'>" + "; ".join(detail) + "</span>"
                   if detail else "")


_GROUND_COLOR, _CYLINDER_COLOR, _BOX_COLOR = "#b9a77e", "#7a5230", "#8e8ea8"
_GROUND_PTS, _STRUCTURE_PTS = "#8c7a3e", "#d95f02"  # LiDAR points on them


def _mesh_trace(name: str, vertices: np.ndarray, faces: np.ndarray, color: str, opacity: float,
                hovertext: str | list[str], flat: bool) -> dict:
    return {"type": "mesh3d", "name": name, **_xyz(vertices),
            "i": faces[:, 0].tolist(), "j": faces[:, 1].tolist(), "k": faces[:, 2].tolist(),
            "color": color, "opacity": opacity, "flatshading": flat, "showlegend": True,
            "lighting": {"ambient": 0.6, "diffuse": 0.6, "specular": 0.05},
            "hoverinfo": "text", "hovertext": hovertext}


def _static_traces(statics: Sequence[StaticPrimitive], lo_ned: np.ndarray,
                   hi_ned: np.ndarray) -> list[dict]:
    """The static world as at most three mesh traces: ground, cylinders, boxes.

    The ground is the plane's polygon inside the scene box (:func:`ground_polygon`,
    translucent); every cylinder is one block of ``2 CYLINDER_SIDES + 2`` vertices
    of one mesh, every box one block of 8; plotly clips what leaves the box.
    """
    out = []
    for prim in statics:
        if isinstance(prim, GroundPlane):
            poly = ground_polygon(prim, lo_ned, hi_ned)
            n = len(poly)
            faces = np.array([(0, m, m + 1) for m in range(1, n - 1)], dtype=int).reshape(-1, 3)
            slope = (f", slope {prim.slope_deg:g}° rising towards {prim.slope_azimuth_deg:g}°"
                     if prim.slope_deg else "")
            out.append(_mesh_trace("ground", poly, faces, _GROUND_COLOR, 0.35,
                                   f"ground {prim.ground_z_m:g} m below z = 0{slope}", flat=True))
            break  # one ground (Scenario.statics holds at most one)
    for kind, name, color in ((Cylinder, "poles (cylinders)", _CYLINDER_COLOR),
                              (Box, "walls, buildings (boxes)", _BOX_COLOR)):
        verts, faces, text = [], [], []
        for j, prim in enumerate(statics):
            if not isinstance(prim, kind) or (kind is Box and prim.moves):
                continue  # a moving box (a lorry) is drawn by its scan points only
            v, f = cylinder_mesh(prim) if kind is Cylinder else box_mesh(prim)
            faces.append(f + sum(len(b) for b in verts))
            verts.append(v)
            what = (f"r = {prim.radius:g} m, height {prim.height:g} m" if kind is Cylinder else
                    "size {:g} x {:g} x {:g} m, yaw {:g}°".format(*prim.size, prim.yaw_deg))
            text += [f"static {j + 1}: {what}"] * len(v)
        if verts:
            # boxes half see-through: a wall in front of the flight must not hide it
            out.append(_mesh_trace(name, np.vstack(verts), np.vstack(faces), color,
                                   0.9 if kind is Cylinder else 0.6, text, flat=kind is Box))
    return out


def _statics_note(statics: Sequence[StaticPrimitive]) -> str:
    n_cyl = sum(isinstance(p, Cylinder) for p in statics)
    n_box = sum(isinstance(p, Box) for p in statics)
    ground = any(isinstance(p, GroundPlane) for p in statics)
    return (f" Static world: {'the ground (clipped to the box), ' if ground else ''}{n_cyl} "
            f"cylinders and {n_box} boxes, intersected by the regenerated scans as in the run; "
            f"scan points coloured by what they hit, the ground and the other statics each "
            f"at most a third of the points drawn.")


def _scene_box(result: RunResult, shown: np.ndarray, ticks: np.ndarray,
               statics: Sequence[StaticPrimitive] = ()) -> tuple:
    """Ranges of the 3-D axes (plot coordinates, m).

    The box holds the path, the goal and every drawn obstacle's r_s sphere at
    the frames at which that obstacle is within the sensor range (an obstacle
    farther away leaves the box, plotly clips it), plus 1 m. With statics: the
    ground below each frame's position within the sensor range of it, and of
    each cylinder or box within the sensor range of a frame's position, its
    bounding box cut to that position's cube of half-side the sensor range
    (so that a long wall or a far ground does not widen the box; a moving box
    where it was at that frame); the static traces are clipped to the box.
    """
    parts = [result.position[ticks], result.goal[None, :]]
    for j in shown:
        near = ticks[result.separation[ticks, j] <= result.sensor_range_m]
        if near.size:
            r = result.radii[j] + result.safety_margin_m
            c = result.obstacle_centers[near, j]
            parts += [c - r, c + r]
    reach = result.sensor_range_m
    at = result.position[ticks]
    for prim in statics:
        if isinstance(prim, Box) and prim.moves:
            # a moving box (no mesh, its points show it): where it was at each
            # frame within the sensor range of the vehicle then
            for k, q in zip(ticks.tolist(), at, strict=True):
                moved = prim.at(float(result.t[k]))
                if float(moved.signed_distance(q)[0]) <= reach:
                    v = box_mesh(moved)[0]
                    parts += [np.maximum(v.min(axis=0), q - reach),
                              np.minimum(v.max(axis=0), q + reach)]
            continue
        near = at[prim.signed_distance(at) <= reach]
        if not near.size:
            continue
        if isinstance(prim, GroundPlane):
            parts.append(np.column_stack([near[:, :2], prim.height_at(near[:, 0], near[:, 1])]))
        else:
            v = (cylinder_mesh(prim) if isinstance(prim, Cylinder) else box_mesh(prim))[0]
            parts += [np.maximum(v.min(axis=0), near - reach),
                      np.minimum(v.max(axis=0), near + reach)]
    pts = np.vstack(parts)
    return pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0  # NED


def build_replay(
    result: RunResult,
    *,
    lidar: LidarParams | None = None,
    statics: Sequence[StaticPrimitive] | None = None,
    frame_rate_hz: float = FRAME_RATE_HZ,
    max_frames: int = MAX_FRAMES,
    max_scan_points: int = MAX_SCAN_POINTS,
    max_obstacles: int = MAX_OBSTACLES,
    max_candidates: int = MAX_CANDIDATES,
    title: str | None = None,
) -> dict[str, Any]:
    """The replay's plotly figure as a JSON-ready dict, and what it holds.

    Parameters
    ----------
    result : RunResult
        The run.
    lidar : LidarParams, optional
        Sensor parameters to regenerate the scans with (noise and dropout are
        ignored); default :func:`scenario_lidar`.
    statics : sequence of GroundPlane, Cylinder or Box, optional
        The run's static world (``Scenario.statics``, in its order): drawn,
        and intersected by the regenerated scans; ``()`` for none; default
        :func:`scenario_statics` (none drawn when a run with statics does
        not find them, and the page says so).
    frame_rate_hz, max_frames, max_scan_points, max_obstacles, max_candidates
        Decimation (module docstring).
    title : str, optional
        Page title; default ``"<scenario> / <algorithm>"``.

    Returns
    -------
    dict
        ``figure`` (``data``, ``layout``, ``frames``: plotly's figure schema),
        ``names`` (trace names), ``animated`` (indices of the traces each frame
        updates), ``frame_times`` (s), ``obstacles`` (drawn), ``scans_checked``,
        ``scans_matching``, ``title``, ``note`` (how the page was made).
    """
    lidar = scenario_lidar(result) if lidar is None else replace(
        lidar, range_noise_std_m=0.0, dropout_prob=0.0)
    found = scenario_statics(result) if statics is None else tuple(statics)
    statics = found or ()
    ticks = replay_ticks(result, frame_rate_hz, max_frames)
    times = result.t[ticks]
    shown = shown_obstacles(result, max_obstacles)
    title = title or f"{result.scenario} / {result.algorithm}"
    margin, body_r = result.safety_margin_m, result.body_radius_m
    verts, faces = unit_sphere()
    pos = result.position

    # which scan, tracker step and decision are in force at each frame
    scan_of = np.array([_last_at_or_before(result.scan_t, t) for t in times], dtype=int)
    step_of = np.array([_last_at_or_before(result.step_t, t) for t in times], dtype=int)
    dec_of = np.array([_last_at_or_before(result.dec_t, t) for t in times], dtype=int)
    wanted = scan_of[(scan_of >= 0)]
    wanted = wanted[~result.scan_lost[wanted].astype(bool)] if wanted.size else wanted
    scans, matching, scan_hits = regenerate_scans(result, wanted, lidar, statics,
                                                  return_hits=True)

    data: list[dict] = []
    names: list[str] = []
    animated: list[int] = []

    def add(trace: dict, dynamic: bool = False) -> int:
        data.append(trace)
        names.append(trace["name"])
        if dynamic:
            animated.append(len(data) - 1)
        return len(data) - 1

    uav_color = RUN_COLORS[0]
    stride = max(1, math.ceil(pos.shape[0] / 2000))
    path_ticks = np.unique(np.append(np.arange(0, pos.shape[0], stride), pos.shape[0] - 1))
    add({"type": "scatter3d", "name": "path (whole run)", "mode": "lines",
         **_xyz(pos[path_ticks]), "line": {"color": "#9db7dc", "width": 2},
         "hoverinfo": "skip", "legendgroup": "uav"})
    obs_path = []
    for j in shown:
        obs_path.append(result.obstacle_centers[ticks, j])
        obs_path.append(np.full((1, 3), np.nan))
    obs_path_arr = np.vstack(obs_path) if obs_path else np.zeros((0, 3))
    add({"type": "scatter3d", "name": "obstacle centre paths", "mode": "lines",
         **_xyz(obs_path_arr), "line": {"color": "#999999", "width": 2, "dash": "dot"},
         "hoverinfo": "skip", "connectgaps": False})
    add({"type": "scatter3d", "name": "goal", "mode": "markers", **_xyz(result.goal),
         "marker": {"size": 8, "color": "gold", "line": {"color": "black", "width": 1}},
         "hovertemplate": "goal<extra></extra>"})
    box_lo, box_hi = _scene_box(result, shown, ticks, statics)
    for trace in _static_traces(statics, box_lo, box_hi):
        add(trace)

    i_flown = add({"type": "scatter3d", "name": "flown path", "mode": "lines",
                   "line": {"color": uav_color, "width": 5}, "hoverinfo": "skip",
                   "legendgroup": "uav", **_xyz(pos[:1])}, dynamic=True)
    i_uav = add({"type": "scatter3d", "name": "vehicle", "mode": "markers",
                 "marker": {"size": 7, "color": uav_color, "line": {"color": "white", "width": 1}},
                 "hovertemplate": "vehicle %{text}<extra></extra>", "text": [""],
                 "legendgroup": "uav", **_xyz(pos[:1])}, dynamic=True)
    # All spheres of one kind in one mesh (one WebGL object: the page opens faster and a
    # frame step redraws less); each obstacle's vertices are one block of len(verts) rows,
    # coloured through an integer intensity: obstacle n of `shown` -> n, no track -> grey.
    n_show, n_v = len(shown), len(verts)
    all_faces = (faces[None, :, :] + (np.arange(n_show) * n_v)[:, None, None]).reshape(-1, 3)
    colors = [OBSTACLE_COLORS[int(j) % len(OBSTACLE_COLORS)] for j in shown] + ["#8c8c8c"]
    top = max(n_show, 1)
    scale = [[n / top, c] for n, c in enumerate(colors[: top + 1])]
    mesh = {"type": "mesh3d", "i": all_faces[:, 0].tolist(), "j": all_faces[:, 1].tolist(),
            "k": all_faces[:, 2].tolist(), "flatshading": False, "showscale": False,
            "colorscale": scale, "cmin": 0, "cmax": top, "intensitymode": "vertex",
            "lighting": {"ambient": 0.6, "diffuse": 0.6, "specular": 0.1},
            "x": [], "y": [], "z": []}
    own = np.repeat(np.arange(n_show), n_v)
    i_true = add({**mesh, "name": "obstacles", "opacity": 0.85, "intensity": own.tolist(),
                  "hoverinfo": "text", "showlegend": True,
                  "hovertext": [f"obstacle {j + 1}: r = {result.radii[j]:.2f} m"
                                for j in shown for _ in range(n_v)]}, dynamic=True)
    i_rs = add({**mesh, "name": "r_s spheres (grey: no track)", "opacity": 0.12,
                "hoverinfo": "text", "hovertext": "", "intensity": own.tolist(),
                "showlegend": True}, dynamic=True)
    i_est = add({"type": "scatter3d", "name": "track estimates", "mode": "markers",
                 "marker": {"size": 4, "color": []},
                 "hovertemplate": "%{text}<extra></extra>", "text": [],
                 "x": [], "y": [], "z": []}, dynamic=True)
    i_pts = add({"type": "scatter3d",
                 "name": "LiDAR points: spheres" if statics else "LiDAR points (scan)",
                 "mode": "markers", "marker": {"size": 1.6, "color": "#333333"},
                 "hoverinfo": "skip", "x": [], "y": [], "z": []}, dynamic=True)
    i_pts_static = i_pts_ground = -1
    if statics:  # the points of the static world, coloured by what they hit
        i_pts_static = add({"type": "scatter3d", "name": "LiDAR points: structure",
                            "mode": "markers", "marker": {"size": 1.6, "color": _STRUCTURE_PTS},
                            "hoverinfo": "skip", "x": [], "y": [], "z": []}, dynamic=True)
        i_pts_ground = add({"type": "scatter3d", "name": "LiDAR points: ground",
                            "mode": "markers", "marker": {"size": 1.6, "color": _GROUND_PTS},
                            "hoverinfo": "skip", "x": [], "y": [], "z": []}, dynamic=True)
    i_kept = add({"type": "scatter3d", "name": "candidates kept", "mode": "markers",
                  "marker": {"size": 3, "color": "#1a9850"},
                  "hovertemplate": "candidate (kept)<extra></extra>",
                  "x": [], "y": [], "z": []}, dynamic=True)
    i_pruned = add({"type": "scatter3d", "name": "candidates pruned", "mode": "markers",
                    "marker": {"size": 2.5, "color": "#d73027"},
                    "hovertemplate": "candidate (pruned)<extra></extra>",
                    "x": [], "y": [], "z": []}, dynamic=True)
    i_aim = add({"type": "scatter3d", "name": "aiming point", "mode": "lines+markers",
                 "line": {"color": "black", "width": 2, "dash": "dash"},
                 "marker": {"size": [0, 6], "color": "black"},
                 "hovertemplate": "aiming point<extra></extra>",
                 "x": [], "y": [], "z": []}, dynamic=True)

    # separation panel (xaxis / yaxis, second legend): static curves, lines and events
    panel2d = {"xaxis": "x", "yaxis": "y", "legend": "legend2"}
    sep = result.separation
    s_stride = max(1, math.ceil(result.t.size / 2000))
    y_hi = result.sensor_range_m + 1.0
    y_lo = min(0.0, float(sep.min()) - 0.2) if sep.size else 0.0
    s_sep = np.asarray(result.static_separation, dtype=float)
    if s_sep.size:
        # the vehicle's distance to the static world (ground, poles, boxes), as logged
        y_lo = min(y_lo, float(s_sep.min()) - 0.2)
        idx = np.unique(np.concatenate([np.arange(0, s_sep.size, s_stride),
                                        [int(np.argmin(s_sep)), s_sep.size - 1]]))
        add({"type": "scatter", "name": "static world", "mode": "lines",
             "x": _num(result.t[idx]), "y": _num(s_sep[idx]), **panel2d,
             "line": {"color": _CYLINDER_COLOR, "width": 2},
             "hovertemplate": "static world: %{y:.2f} m at %{x:.2f} s<extra></extra>"})
    for j in shown:
        idx = np.unique(np.concatenate([np.arange(0, result.t.size, s_stride),
                                        [int(np.argmin(sep[:, j])), result.t.size - 1]]))
        # named by the obstacle: the legend of its colour in both panels
        add({"type": "scatter", "name": f"obstacle {j + 1}", "mode": "lines",
             "x": _num(result.t[idx]), "y": _num(sep[idx, j]), **panel2d,
             "line": {"color": OBSTACLE_COLORS[int(j) % len(OBSTACLE_COLORS)], "width": 2},
             "legendgroup": f"obs{j}",
             "hovertemplate": f"obstacle {j + 1}: %{{y:.2f}} m at %{{x:.2f}} s<extra></extra>"})
    t_end = float(result.t[-1])
    for label, y, color, dash in ((f"safety margin {margin:g} m", margin, "#444444", "dash"),
                                  (f"body radius {body_r:g} m", body_r, "#c7282d", "dot")):
        add({"type": "scatter", "name": label, "mode": "lines", "x": [0.0, t_end], "y": [y, y],
             **panel2d, "line": {"color": color, "width": 1.5, "dash": dash},
             "hoverinfo": "name"})
    events = extract_events(result)
    for key, (symbol, label) in EVENT_MARKERS.items():
        ex, ey, txt, col = [], [], [], []
        for e in events:
            if e.key != key or e.time_s is None or e.obstacle not in set(shown.tolist()):
                continue
            k = int(np.clip(round(e.time_s / result.dt), 0, result.t.size - 1))
            ex.append(e.time_s)
            ey.append(float(sep[k, e.obstacle]) if e.value is None else e.value)
            txt.append(f"obstacle {e.obstacle + 1}: {label} at {e.time_s:.2f} s"
                       + (f", {e.value:.2f} m" if e.value is not None else ""))
            col.append(OBSTACLE_COLORS[e.obstacle % len(OBSTACLE_COLORS)])
        add({"type": "scatter", "name": label, "mode": "markers", "x": _num(np.array(ex)),
             "y": _num(np.array(ey)), **panel2d, "text": txt,
             "hovertemplate": "%{text}<extra></extra>",
             "marker": {"symbol": symbol, "size": 10, "color": col or "black",
                        "line": {"color": "black", "width": 1}}})
    vx, vy, annotations = [], [], []
    for e in _vehicle_events(events):
        vx += [e.time_s, e.time_s, None]
        vy += [y_lo, y_hi, None]
        annotations.append({"x": e.time_s, "y": 1.0, "xref": "x", "yref": "y domain",
                            "text": VEHICLE_EVENTS[e.key], "showarrow": False,
                            "textangle": -90, "xanchor": "right", "yanchor": "top",
                            "font": {"size": 10, "color": "#555555"}})
    add({"type": "scatter", "name": "avoidance / goal / collision", "mode": "lines",
         "x": vx, "y": vy, **panel2d,
         "line": {"color": "#777777", "width": 1, "dash": "dot"}, "hoverinfo": "skip"})
    i_cursor = add({"type": "scatter", "name": "now", "mode": "lines", "x": [0.0, 0.0],
                    "y": [y_lo, y_hi], **panel2d, "hoverinfo": "skip",
                    "line": {"color": "black", "width": 2}, "showlegend": False}, dynamic=True)

    # frames: the animated traces only, in ``animated`` order
    frames = []
    tracks_step = np.asarray(result.track_step)
    for f, (k, t) in enumerate(zip(ticks.tolist(), times.tolist(), strict=True)):
        k = int(k)
        step, g, s = int(step_of[f]), int(dec_of[f]), int(scan_of[f])
        upd: dict[int, dict] = {}
        flown = ticks[: f + 1]
        flown = np.append(flown[:: max(1, math.ceil(flown.size / 150))], k)
        upd[i_flown] = _xyz(pos[flown])
        upd[i_uav] = {**_xyz(pos[k]), "text": [f"t = {t:.2f} s, speed "
                                               f"{np.linalg.norm(result.velocity[k]):.2f} m/s"]}
        rows = np.arange(0)
        if step >= 0 and tracks_step.size:
            lo, hi = np.searchsorted(tracks_step, [step, step + 1])
            rows = np.arange(lo, hi)
        true_v, rs_v, rs_col, rs_txt = [], [], [], []
        for n, j in enumerate(shown):
            true_v.append(result.obstacle_centers[k, j] + result.radii[j] * verts)
            centre, rad, tracked, label = _rs_sphere(result, int(j), k, step, rows)
            rs_v.append(centre + rad * verts)
            rs_col.append(n if tracked else top)
            rs_txt.append(f"obstacle {j + 1}: {label}")
        empty = np.zeros((0, 3))
        upd[i_true] = _xyz(np.vstack(true_v) if true_v else empty)
        upd[i_rs] = {**_xyz(np.vstack(rs_v) if rs_v else empty), "hovertext": "<br>".join(rs_txt),
                     "intensity": np.repeat(rs_col, n_v).tolist()}
        est_txt = [
            f"track {int(result.track_id[r])} ({'usable' if result.track_usable[r] else 'new'}), "
            f"r = {result.track_radius[r]:.2f} m, "
            f"|v| = {np.linalg.norm(result.track_x[r, 3:6]):.2f} m/s" for r in rows]
        shade = ["black" if result.track_usable[r] else "#aaaaaa" for r in rows]
        upd[i_est] = {**_xyz(result.track_x[rows, 0:3]), "text": est_txt,
                      "marker": {"color": shade}}
        pts = scans.get(s, np.zeros((0, 3))) if s >= 0 else np.zeros((0, 3))
        if statics:
            hit = scan_hits.get(s, np.zeros(0, dtype=int)) if s >= 0 else np.zeros(0, dtype=int)
            on_spheres, on_structure, on_ground = split_scan_points(pts, hit, max_scan_points)
            upd[i_pts] = _xyz(on_spheres)
            upd[i_pts_static] = _xyz(on_structure)
            upd[i_pts_ground] = _xyz(on_ground)
        else:
            upd[i_pts] = _xyz(decimate_points(pts, max_scan_points))
        cand, kept = (decision_candidates(result, g) if g >= 0
                      else (np.zeros((0, 3)), np.zeros(0, bool)))
        drawn_kept, drawn_pruned = decimate_candidates(cand, kept, max_candidates)
        upd[i_kept] = _xyz(drawn_kept)
        upd[i_pruned] = _xyz(drawn_pruned)
        aim = result.dec_aiming[g] if g >= 0 else np.full(3, np.nan)
        upd[i_aim] = _xyz(np.vstack([pos[k], aim])) if np.isfinite(aim).all() else _xyz(
            np.zeros((0, 3)))
        upd[i_cursor] = {"x": [t, t], "y": [y_lo, y_hi]}
        status = _status_line(result, t, k, step, g, kept, len(drawn_kept) + len(drawn_pruned),
                              len(drawn_pruned))
        if s >= 0 and result.scan_lost[s]:
            status += " · scan lost"
        # each update names its trace type, so that it validates as that type (plotly.py)
        frames.append({"name": str(f), "traces": animated,
                       "data": [{"type": data[i]["type"], **upd[i]} for i in animated],
                       "layout": {"title": {"text": status}}})
    # the figure starts at frame 0
    for i, d in zip(animated, frames[0]["data"], strict=True):
        data[i] = _merge(data[i], d)

    lo, hi = box_lo * _NED_TO_PLOT, box_hi * _NED_TO_PLOT  # plot axes: altitude up
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    span = np.maximum(hi - lo, 1e-6)
    aspect = span / span.max()
    # one tick step on the three axes (at most 5 ticks on the longest): the tick labels
    # repeat across axes, and plotly turns each distinct 3-D label into triangles once
    ticks3d = {"tickmode": "linear", "tick0": 0.0, "dtick": _tick_step(float(span.max()) / 4.0)}
    scene = {
        "domain": {"x": [0.0, 0.64], "y": [0.08, 1.0]},
        # short titles: each 3-D title is triangulated at load, at a cost that grows with
        # its length (about 0.1 s for "altitude -z (m)" on a loaded 2-core machine)
        "xaxis": {"title": {"text": "N (m)"}, "range": [lo[0], hi[0]], **ticks3d},
        # east drawn reversed (range high to low): (north, east, altitude) is a left-handed
        # triad, and the reversal keeps the view of the world unmirrored
        "yaxis": {"title": {"text": "E (m)"}, "range": [hi[1], lo[1]], **ticks3d},
        "zaxis": {"title": {"text": "alt (m)"}, "range": [lo[2], hi[2]], **ticks3d},
        "aspectmode": "manual",
        "aspectratio": {"x": float(aspect[0]), "y": float(aspect[1]), "z": float(aspect[2])},
        # seen from the south-east and above: north to the right, altitude up
        "camera": {"eye": {"x": -0.35, "y": -1.05, "z": 0.3}, "up": {"x": 0, "y": 0, "z": 1},
                   "center": {"x": 0, "y": 0, "z": -0.1}},
        "uirevision": "replay",
    }
    step_args = {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
                 "transition": {"duration": 0}}
    slider = {
        "active": 0, "x": 0.02, "len": 0.96, "y": 0.0, "yanchor": "top", "pad": {"t": 10},
        # no per-step label: plotly measures every distinct step label at load (0.3 s for
        # 105 frames on a loaded machine); the title line and the cursor give the time
        "currentvalue": {"visible": False},
        # one step per frame: the tick labels would overlap, the separation plot has the axis
        "font": {"color": "rgba(0,0,0,0)"}, "ticklen": 3, "minorticklen": 0,
        "steps": [{"label": "", "value": str(f), "method": "animate",
                   "args": [[str(f)], step_args]} for f in range(len(times))],
    }
    layout = {
        "title": {"text": frames[0]["layout"]["title"]["text"], "x": 0.01, "font": {"size": 14}},
        "scene": scene,
        "xaxis": {"domain": [0.67, 1.0], "anchor": "y", "range": [0.0, t_end],
                  "title": {"text": "time (s)"}},
        "yaxis": {"domain": [0.5, 1.0], "anchor": "x", "range": [y_lo, y_hi],
                  "title": {"text": "separation to surface (m)"}},
        # the legends are HTML beside the plot (see _legend_html): plotly's SVG legend
        # measured every entry's text at load and was the costliest part of the first draw
        "showlegend": False,
        "margin": {"l": 10, "r": 20, "t": 54, "b": 10},
        "sliders": [slider],
        "annotations": annotations,
        "uirevision": "replay",
        "hovermode": "closest",
        "paper_bgcolor": "white",
    }
    n_scans = len(scans)
    note = (
        "3-D axes in metres: N = north x, E = east y, alt = altitude −z (NED drawn with "
        "altitude up). "
        f"Frames every {_step_s(times):.2f} s of simulated time ({len(frames)} frames). "
        f"LiDAR points regenerated noise-free from the logged positions (no range noise, "
        f"dropout or clutter); {matching} of {n_scans} regenerated scans match the logged "
        f"point counts (per obstacle and in all); at most {max_scan_points} points per scan "
        "(every k-th ray). "
        f"{len(shown)} of {len(result.radii)} obstacles drawn."
        + (_statics_note(statics) if statics else "")
        + (" The run had a static world (ground, poles or boxes) that was not found: it is "
           "not drawn and the scans were regenerated without it." if found is None else "")
        + (f" Candidates: those the run logged (at most {_logged_per_decision(result)} per "
           f"decision, every k-th plus the chosen one, with the law's own pruning verdict), "
           f"at most {max_candidates} drawn per decision."
           if len(result.dec_cand_points) else " Candidates were not logged by this run.")
    )
    return {
        "figure": {"data": data, "layout": layout, "frames": frames},
        "names": tuple(names),
        "animated": tuple(animated),
        "frame_times": times,
        "obstacles": tuple(int(j) for j in shown),
        "scans_checked": n_scans,
        "scans_matching": matching,
        "title": title,
        "note": note,
        "legend": _legend_entries(data, shown),
    }


def _legend_entries(data: list[dict], shown: np.ndarray) -> list[dict]:
    """Legend rows: group ("3-D view" or "separation plot"), label, traces, swatch.

    One row per trace that plotly would list (``showlegend`` not False); the
    per-obstacle separation curves name the obstacle colours of both panels.
    """
    rows = []
    for i, d in enumerate(data):
        if d.get("showlegend") is False or (d["type"] == "mesh3d" and not d.get("showlegend")):
            continue
        group = "separation plot" if d["type"] == "scatter" else "3-D view"
        rows.append({"group": group, "label": d["name"], "traces": [i], "swatch": _swatch(d)})
    return rows


def _swatch(d: dict) -> str:
    """A 28 x 12 px SVG of how trace ``d`` is drawn (line, marker or sphere colours)."""
    from html import escape

    def svg(body: str) -> str:
        return f'<svg width="28" height="12" viewBox="0 0 28 12">{body}</svg>'

    if d["type"] == "mesh3d" and "colorscale" not in d:  # one colour (the static world)
        return svg(f'<rect x="3" y="1" width="22" height="10" fill="{escape(d["color"])}" '
                   f'fill-opacity="{max(d["opacity"], 0.3):.2f}"/>')
    if d["type"] == "mesh3d":
        stops = [c for _, c in d["colorscale"]]
        # the last stop is the grey of an r_s drawn from the truth
        stops = stops[:1] + stops[-1:] if d["opacity"] < 0.5 else stops[:-1]
        step = 26 / max(len(stops), 1)
        return svg("".join(
            f'<rect x="{1 + n * step:.1f}" y="1" width="{step:.1f}" height="10" '
            f'fill="{escape(c)}" fill-opacity="{max(d["opacity"], 0.3):.2f}"/>'
            for n, c in enumerate(stops)))
    mode = d.get("mode", "")
    body = ""
    if "lines" in mode:
        line = d.get("line", {})
        dash = {"dash": "4,3", "dot": "1.5,2.5"}.get(line.get("dash", ""), "")
        width = min(float(line.get("width", 2)), 5.0)
        body += (f'<line x1="1" y1="6" x2="27" y2="6" stroke="{escape(line.get("color", "#444"))}"'
                 f' stroke-width="{width:g}"' + (f' stroke-dasharray="{dash}"' if dash else "")
                 + "/>")
    if "markers" in mode:
        m = d.get("marker", {})
        color = m.get("color", "black")
        color = color[0] if isinstance(color, list) and color else color
        color = color if isinstance(color, str) else "black"
        size = m.get("size", 6)
        size = max(size) if isinstance(size, list) and size else size
        r = max(1.5, min(float(size) / 2.0, 5.0))
        symbol = m.get("symbol", "circle")
        edge = m.get("line", {}).get("color")
        stroke = f' stroke="{escape(edge)}" stroke-width="1"' if edge else ""
        if symbol == "circle-open":
            body += (f'<circle cx="14" cy="6" r="{r:g}" fill="none" stroke="{escape(color)}" '
                     'stroke-width="1.5"/>')
        elif symbol == "square":
            body += (f'<rect x="{14 - r:g}" y="{6 - r:g}" width="{2 * r:g}" height="{2 * r:g}" '
                     f'fill="{escape(color)}"{stroke}/>')
        elif symbol == "star":
            pts = " ".join(f"{14 + (r if k % 2 == 0 else r / 2.2) * math.sin(k * math.pi / 5):.1f},"
                           f"{6 - (r if k % 2 == 0 else r / 2.2) * math.cos(k * math.pi / 5):.1f}"
                           for k in range(10))
            body += f'<polygon points="{pts}" fill="{escape(color)}"{stroke}/>'
        else:
            body += f'<circle cx="14" cy="6" r="{r:g}" fill="{escape(color)}"{stroke}/>'
    return svg(body)


def _legend_html(rows: list[dict]) -> str:
    """The legends as HTML: one column per group; clicking a row hides or shows its traces."""
    from html import escape

    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["group"], []).append(row)
    cols = []
    for group, items in groups.items():
        lines = "".join(
            f'<div class="lg" data-traces="{",".join(map(str, r["traces"]))}">{r["swatch"]}'
            f"<span>{escape(r['label'])}</span></div>" for r in items)
        cols.append(f'<div class="lgcol"><div class="lgtitle">{escape(group)}</div>{lines}</div>')
    return "".join(cols)


def _logged_per_decision(result: RunResult) -> int:
    off = np.asarray(result.dec_cand_offsets)
    return int(np.diff(off).max()) if off.size > 1 else 0


def _tick_step(at_least: float) -> float:
    """Smallest of 1, 2, 5 x 10^n m not below ``at_least`` (m)."""
    if not at_least > 0.0:
        return 1.0
    base = 10.0 ** math.floor(math.log10(at_least))
    return next(m * base for m in (1.0, 2.0, 5.0, 10.0) if m * base >= at_least * (1 - 1e-9))


def _step_s(times: np.ndarray) -> float:
    return float(np.median(np.diff(times))) if times.size > 1 else 0.0


def _vehicle_events(events: list[Event]) -> list[Event]:
    return [e for e in events if e.key in VEHICLE_EVENTS and e.time_s is not None]


def _merge(base: dict, upd: dict) -> dict:
    out = dict(base)
    for key, value in upd.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


# -------------------------------------------------------------------- page
_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__TITLE__</title>
<script>
(function () {
  // Record what goes wrong, for people and for headless tests (see replay-status).
  var status = {ready: false, errors: [], warnings: [], marks: {head: performance.now()}};
  window.__replayStatus = status;
  function show() {
    var el = document.getElementById("replay-status");
    if (el) { el.textContent = JSON.stringify(status); }
  }
  window.__replayShow = show;
  window.addEventListener("error", function (e) {
    status.errors.push(String(e.message) + " (" + e.filename + ":" + e.lineno + ")"); show();
  });
  window.addEventListener("unhandledrejection", function (e) {
    status.errors.push("unhandled rejection: " + String(e.reason)); show();
  });
  var err = console.error, warn = console.warn;
  console.error = function () {
    status.errors.push(Array.prototype.join.call(arguments, " ")); show();
    return err.apply(console, arguments);
  };
  console.warn = function () {
    status.warnings.push(Array.prototype.join.call(arguments, " ")); show();
    return warn.apply(console, arguments);
  };
})();
</script>
<style>
  body { margin: 0; font-family: sans-serif; font-size: 13px; }
  #bar { padding: 4px 8px; display: flex; gap: 6px; align-items: center; flex-wrap: wrap; }
  #bar button { font-size: 13px; }
  #bar details { color: #555; }
  #replay { width: 100vw; height: calc(100vh - 36px); }
  #legend { position: absolute; left: 67vw; top: calc(36px + 0.6 * (100vh - 36px));
            display: flex; gap: 24px; font-size: 11px; z-index: 5; }
  #legend .lgtitle { font-size: 12px; margin-bottom: 3px; }
  #legend .lg { display: flex; align-items: center; gap: 6px; height: 17px; cursor: pointer; }
  #legend .lg.off { opacity: 0.35; }
</style>
</head>
<body>
<div id="bar">
  <button id="play-slow" title="half real time">&#9654; 0.5&times;</button>
  <button id="play-1" title="real time">&#9654; 1&times;</button>
  <button id="play-4" title="four times real time">&#9654; 4&times;</button>
  <button id="pause">&#10074;&#10074; pause</button>
  <details><summary>about this replay</summary><span id="note">__NOTE__</span></details>
</div>
<div id="replay"></div>
<div id="legend">__LEGEND__</div>
<pre id="replay-status" hidden></pre>
<script>__PLOTLYJS__</script>
<script type="application/json" id="replay-figure">__FIGURE__</script>
<script>
(function () {
  var status = window.__replayStatus, show = window.__replayShow;
  function mark(name) { status.marks[name] = Math.round(performance.now()); }
  mark("plotly_parsed");
  // the figure is JSON data, not JavaScript: JSON.parse reads it faster than the engine
  // parses a 2 MB object literal
  var FIG = JSON.parse(document.getElementById("replay-figure").textContent);
  mark("data_parsed");
  var TIMES = __TIMES__;
  var gd = document.getElementById("replay");
  var n = FIG.frames.length, current = 0, playing = null;
  var opts = {mode: "immediate", frame: {duration: 0, redraw: true}, transition: {duration: 0}};
  function goTo(f) {
    f = Math.max(0, Math.min(n - 1, f));
    current = f; status.frame = f; show();
    return Plotly.animate(gd, [String(f)], opts);
  }
  function pause() { playing = null; }
  function play(speed) {
    var f0 = current >= n - 1 ? 0 : current;
    playing = {speed: speed, wall0: performance.now(), t0: TIMES[f0], f0: f0};
    if (f0 !== current) { goTo(f0).then(tick); } else { tick(); }
  }
  function tick() {
    if (!playing) { return; }
    var target = playing.t0 + playing.speed * (performance.now() - playing.wall0) / 1000;
    var f = playing.f0;
    while (f + 1 < n && TIMES[f + 1] <= target) { f += 1; }
    var done = f >= n - 1;
    var next = f !== current ? goTo(f) : Promise.resolve();
    var mine = playing;
    next.then(function () {
      if (playing !== mine) { return; }
      if (done) { playing = null; } else { window.requestAnimationFrame(tick); }
    });
  }
  document.getElementById("play-slow").onclick = function () { play(0.5); };
  document.getElementById("play-1").onclick = function () { play(1.0); };
  document.getElementById("play-4").onclick = function () { play(4.0); };
  document.getElementById("pause").onclick = pause;
  function hashFrame() {
    var m = /frame=(\\d+)/.exec(window.location.hash);
    return m ? parseInt(m[1], 10) : 0;
  }
  // WebGL at the screen's pixel ratio (plotly's default, 2, draws 4x the pixels of a
  // common screen: slow with software rendering)
  var ratio = Math.max(1, Math.min(2, window.devicePixelRatio || 1));
  Plotly.newPlot(gd, FIG.data, FIG.layout,
                 {responsive: true, displaylogo: false, plotGlPixelRatio: ratio})
    .then(function () { mark("new_plot"); return Plotly.addFrames(gd, FIG.frames); })
    .then(function () {
      mark("frames_added");
      gd.on("plotly_sliderchange", function (e) {
        if (e.interaction) { pause(); }
        current = e.slider.active; status.frame = current; show();
      });
      window.addEventListener("hashchange", function () { pause(); goTo(hashFrame()); });
      // the HTML legend toggles its traces, as plotly's legend would
      Array.prototype.forEach.call(document.querySelectorAll("#legend .lg"), function (el) {
        el.onclick = function () {
          var idx = el.getAttribute("data-traces").split(",").map(Number);
          var off = !el.classList.contains("off");
          el.classList.toggle("off", off);
          Plotly.restyle(gd, {visible: off ? false : true}, idx);
        };
      });
      var f = hashFrame();  // the figure is drawn at frame 0
      if (f === 0) { status.frame = 0; show(); return null; }
      return goTo(f);
    })
    .then(function () {
      mark("first_frame");
      status.n_frames = gd._transitionData._frames.length;
      status.n_traces = gd.data.length;
      status.trace_points = gd.data.map(function (d) { return d.x ? d.x.length : 0; });
      status.slider_active = (gd._fullLayout.sliders[0] || {}).active;
      status.webgl = !!gd.querySelector("canvas");
      status.load_ms = Math.round(performance.now());
      status.ready = true; show();
    })
    .catch(function (e) { status.errors.push("init: " + String(e)); show(); });
  window.replay = {goTo: goTo, play: play, pause: pause};
})();
</script>
</body>
</html>
"""


def _js(obj: Any) -> str:
    """JSON for a <script> block: no NaN, and no "<" (written \\u003c), so that nothing in
    it can end the block or change how the HTML parser reads it ("</", "<!--")."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


PLOTLY_GL3D_BUNDLE = Path(__file__).with_name("vendor") / "plotly-gl3d.min.js"
"""plotly.js's gl3d partial bundle, vendored (see ``vendor/README.md``): scatter,
scatter3d and mesh3d in 1.75 MB instead of the 4.8 MB full bundle."""


def plotly_bundle() -> tuple[str, str]:
    """The plotly.js inlined in a replay, and its name.

    The vendored gl3d partial bundle (:data:`PLOTLY_GL3D_BUNDLE`) when present,
    else the full bundle of the ``plotly`` package (``tubeavoid[view]``).

    Raises
    ------
    ImportError
        Neither is available.
    """
    if PLOTLY_GL3D_BUNDLE.is_file():
        return PLOTLY_GL3D_BUNDLE.read_text(encoding="utf-8"), "plotly.js gl3d partial bundle"
    from plotly.offline import get_plotlyjs

    return get_plotlyjs(), "plotly.js full bundle (plotly package)"


def replay_html(built: dict[str, Any]) -> str:
    """The self-contained page of a :func:`build_replay` result (plotly.js inlined)."""
    from html import escape

    bundle, _ = plotly_bundle()
    page = _PAGE
    for key, value in (
        ("__TITLE__", escape(built["title"])),
        ("__NOTE__", escape(built["note"])),
        ("__LEGEND__", _legend_html(built["legend"])),
        ("__FIGURE__", _js(built["figure"])),
        ("__TIMES__", _js([round(float(t), 4) for t in built["frame_times"]])),
    ):
        page = page.replace(key, value)
    # last, so that nothing in the bundle is taken for a placeholder
    return page.replace("__PLOTLYJS__", bundle)


def write_replay(
    result: RunResult,
    path: str | Path,
    *,
    lidar: LidarParams | None = None,
    statics: Sequence[StaticPrimitive] | None = None,
    frame_rate_hz: float = FRAME_RATE_HZ,
    max_frames: int = MAX_FRAMES,
    max_scan_points: int = MAX_SCAN_POINTS,
    max_obstacles: int = MAX_OBSTACLES,
    max_candidates: int = MAX_CANDIDATES,
    title: str | None = None,
) -> ReplayInfo:
    """Write the interactive replay of ``result`` as one self-contained HTML file.

    Parameters are those of :func:`build_replay`; ``path`` is the ``.html``
    file written (its folder must exist).

    Returns
    -------
    ReplayInfo
    """
    built = build_replay(result, lidar=lidar, statics=statics, frame_rate_hz=frame_rate_hz,
                         max_frames=max_frames, max_scan_points=max_scan_points,
                         max_obstacles=max_obstacles, max_candidates=max_candidates,
                         title=title)
    path = Path(path)
    path.write_text(replay_html(built), encoding="utf-8")
    return ReplayInfo(
        path=path,
        size_bytes=path.stat().st_size,
        n_frames=len(built["figure"]["frames"]),
        n_traces=len(built["figure"]["data"]),
        trace_names=built["names"],
        animated=built["animated"],
        frame_times=built["frame_times"],
        obstacles=built["obstacles"],
        scans_checked=built["scans_checked"],
        scans_matching=built["scans_matching"],
    )


def write_index_html(path: str | Path, title: str, entries: list[tuple[str, str, str]]) -> Path:
    """Write a plain HTML page of links (e.g. a reproduction's replays, figures, report).

    Parameters
    ----------
    path : str or Path
        The ``index.html`` written.
    title : str
        Page heading.
    entries : list of (section, label, href)
        Links grouped under their section, sections and links in the order
        given; ``href`` relative to the page's folder (e.g.
        ``"replays/sim2-tube.html"``).

    Returns
    -------
    Path
    """
    from html import escape
    from urllib.parse import quote

    sections: dict[str, list[tuple[str, str]]] = {}
    for section, label, href in entries:
        sections.setdefault(section, []).append((label, href))
    body = [f"<h1>{escape(title)}</h1>"]
    for section, links in sections.items():
        body.append(f"<h2>{escape(section)}</h2>\n<ul>")
        body += [f'<li><a href="{escape(quote(href, safe="/#=?&"))}">{escape(label)}</a></li>'
                 for label, href in links]
        body.append("</ul>")
    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{escape(title)}</title>\n<style>body {{ font-family: sans-serif; "
            "margin: 2em; }}</style>\n</head>\n<body>\n" + "\n".join(body)
            + "\n</body>\n</html>\n")
    path = Path(path)
    path.write_text(page, encoding="utf-8")
    return path
