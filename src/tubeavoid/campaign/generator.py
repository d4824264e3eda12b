"""Random encounter generator: seeded, reproducible, every encounter a scenario file.

Each encounter is an ordinary :class:`~tubeavoid.scenario.Scenario`, written
with :func:`~tubeavoid.scenario.scenario_to_toml`, so that ``tubeavoid run
FILE`` reruns any one of them alone. The vehicle starts at rest at the origin
and flies to a goal ``D`` metres north (+x, NED), ``D`` drawn from
``goal_distance_m``.

Design rules (all checked on a 0.05 s grid against the kinematic straight
flight of :func:`straight_flight`, the flight of the ``none`` algorithm: after
a 0.12 s start delay accelerate at ``straight_accel_mps2`` (3.57 m/s^2, the
tilt limit) up to the cruise speed (3.6 m/s) along the line to the goal, stop
at the goal):

* Collision course: the obstacle's centre is, at the planned crossing time
  ``t_c``, at most ``hit_offset_fraction`` of its radius away from the
  straight-flight position, so its surface passes well within the vehicle's
  body radius (0.4 m) of the straight path. In a multi-threat encounter the
  first obstacle is such a collision course and every other one is a threat
  in the sense of eq. (4): its surface comes within the safety margin (2 m)
  of the straight path (centre offset up to radius plus margin). Eight
  spheres a few metres wide all dead on a 30 m path within a 10 s flight
  would have to overlap one another.
* Clear ("near miss") encounter, a fraction ``clear_fraction`` of all: every
  obstacle's surface passes between ``clear_separation_m`` of the straight
  path, never closer than the safety margin plus 0.25 m; these make the
  nuisance rate (maneuvers that were not needed) measurable.
* Seen early enough to be avoidable: the obstacle's surface is outside the
  sensor range (20 m) at t = 0 by at least 0.5 m, and it enters the range at
  least ``min_warning_s`` (2.5 s: 1 s track convergence plus reaction) before
  ``t_c``.
* The crossing happens at least 1 s before the straight flight would reach the
  goal, and while the vehicle is in the air the obstacle's speed stays within
  ``speed_mps`` widened by half (0.5 x low to 1.5 x high), so that its
  acceleration does not turn it into another kind of encounter; for the same
  reason its velocity when it enters the sensor range is within 45 degrees of
  its velocity at the crossing (which sets the class).
* Several obstacles of one encounter keep their surfaces at least
  ``min_obstacle_gap_m`` apart within 1 s of either one's planned crossing,
  so that LiDAR clustering sees them apart where it matters (elsewhere they
  may pass through each other: like the paper, obstacle-obstacle collisions
  are not modelled).

The obstacle's motion is built backwards from the crossing: its velocity at
``t_c`` (speed from ``speed_mps``, direction by class, relative to the path
direction), a constant acceleration (magnitude up to ``accel_max_mps2``) and,
for maneuvering obstacles, piecewise-constant acceleration changes; the state
at t = 0 is solved so that the centre passes the crossing point at ``t_c``.
Draws that break a rule are rejected and redrawn, so parameter distributions
are conditioned on the rules (e.g. fast head-on obstacles, seen too late by a
20 m sensor, are rarer than ``speed_mps`` alone would give).

Classes (names used in outputs):

``head_on``
    velocity within 20 degrees (azimuth) and 10 degrees (elevation) of the
    reverse path direction.
``crossing``
    velocity 60 to 120 degrees from the path direction, either side,
    elevation within 15 degrees.
``overtaking``
    velocity within 15 degrees of the path direction: either the vehicle
    catches a slow obstacle ahead or a fast one comes from behind.
``vertical``
    from below or above, like the paper's Sim I: elevation 30 to 70 degrees,
    rising (from below) or descending (from above), any azimuth.
``multi_threat``
    ``n_obstacles`` spheres, each of a random single class, crossing the
    path within ``1.5 + 0.5 (n - 2)`` s of a common time.
``maneuvering``
    one sphere of a random single class with ``n_maneuvers`` acceleration
    changes (``[[obstacles.maneuvers]]``) between 0.5 s and ``t_c + 1`` s,
    magnitudes up to ``maneuver_accel_max_mps2``.

``urban`` (only when asked for: :data:`~tubeavoid.campaign.config.EXTRA_CLASSES`)
    a flat ground (``ground_z_m``, else ``urban_ground_z_m``) with poles
    (cylinders 0.15-0.5 m wide, 4-14 m tall), walls (boxes 3-10 m long,
    0.3-0.6 m thick, 3-12 m tall, any yaw) and buildings (boxes 3-8 m
    wide, 4-15 m tall) standing on it within 12 m of the path, plus
    ``urban_spheres`` moving spheres (head-on, crossing or overtaking;
    crossings bunched as in ``multi_threat``). Rules: at least one primitive
    comes within the safety margin of the straight path (it must be
    avoided); every two primitives keep ``urban_min_gap_m`` of horizontal
    surface distance (the vehicle can pass between any two); the start and
    the goal are at least 4 m from every primitive; the spheres keep 0.5 m
    from every primitive and from the ground while the vehicle flies (no
    sphere flies through a wall).

The ground option (``ground_z_m``) adds a flat ground to every encounter of
any class, drawn from the encounter's own stream ``default_rng([s, i, 2])``:
the encounters are otherwise exactly those without it (their spheres are not
checked against it: a ``vertical`` sphere from below rises out of it).

Randomness: encounter ``i`` of seed ``s`` draws from
``numpy.random.default_rng([s, i, 0])`` only, so it does not depend on how
many encounters are generated; its simulation seed (sensor noise) is drawn
from ``SeedSequence([s, i, 1])``, its ground from ``default_rng([s, i, 2])``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tubeavoid.campaign.config import CLASSES, FaultConfig, GeneratorConfig
from tubeavoid.campaign.encounter import Encounter, ObstacleDesign
from tubeavoid.campaign.kinematics import (
    evaluate,
    segments,
    straight_arrival_time,
    straight_flight,
)
from tubeavoid.scenario import Scenario, scenario_to_toml
from tubeavoid.world.obstacles import ObstacleMotion
from tubeavoid.world.static import Box, Cylinder, GroundPlane, StaticPrimitive

SINGLE_CLASSES = CLASSES[:4]
"""Classes with one obstacle whose motion is set by its direction alone."""
URBAN_SPHERE_CLASSES = ("head_on", "crossing", "overtaking")
"""Single classes of an urban encounter's spheres (none rises out of the ground)."""

_GRID_DT_S = 0.05
_START_CLEARANCE_M = 0.5
_CLEAR_MIN_EXTRA_M = 0.25
_SPEED_BAND = (0.5, 1.5)
_MAX_TURN_COS = math.cos(math.radians(45.0))
_MULTI_SPREAD_S = 1.5
_MULTI_SPREAD_PER_OBSTACLE_S = 0.5
_ATTEMPTS_PER_OBSTACLE = 300
_RESTARTS = 200
# Whole redraws of an encounter (goal distance and plan) before giving up. 20
# was enough for the first vehicle; with the faster calibrated one a dense
# multi-threat draw of seed 2026 (encounter 413) needed more. Encounters that
# succeed within fewer restarts are unchanged by this bound.
_GAP_WINDOW_S = 1.0
_URBAN_LATERAL_M = 12.0  # primitives stand within this of the path (|y|), m
_URBAN_END_CLEARANCE_M = 4.0  # start and goal to any primitive, m
_URBAN_SPHERE_CLEARANCE_M = 0.5  # moving sphere surface to any primitive or the ground, m
_URBAN_ATTEMPTS = 400  # draws of one primitive before the encounter is redrawn


class GenerationError(RuntimeError):
    """No encounter satisfying the rules was found within the attempt budget."""



# ------------------------------------------------------------------ sampling
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    return _unit(rng.normal(size=3))


def _direction(kind: str, rng: np.random.Generator) -> np.ndarray:
    """Unit velocity direction for a single class, NED, path along +x."""
    deg = math.radians
    if kind == "head_on":
        az = math.pi + deg(rng.uniform(-20.0, 20.0))
        el = deg(rng.uniform(-10.0, 10.0))
    elif kind == "crossing":
        az = rng.choice([-1.0, 1.0]) * deg(90.0 + rng.uniform(-30.0, 30.0))
        el = deg(rng.uniform(-15.0, 15.0))
    elif kind == "overtaking":
        az = deg(rng.uniform(-15.0, 15.0))
        el = deg(rng.uniform(-10.0, 10.0))
    elif kind == "vertical":
        az = rng.uniform(0.0, 2.0 * math.pi)
        el = rng.choice([-1.0, 1.0]) * deg(rng.uniform(30.0, 70.0))
    else:  # pragma: no cover - callers pass single classes only
        raise ValueError(kind)
    # elevation > 0 is upward, i.e. towards -z in NED
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])


@dataclass(frozen=True)
class _Context:
    cfg: GeneratorConfig
    goal_distance_m: float
    cruise_mps: float
    range_m: float
    margin_m: float
    body_radius_m: float
    times: np.ndarray
    path: np.ndarray
    t_arrival: float


def _sample_obstacle(
    rng: np.random.Generator,
    ctx: _Context,
    kind: str,
    t_c: float,
    mode: str,
    maneuvering: bool,
) -> tuple[ObstacleMotion, ObstacleDesign] | None:
    """One draw of an obstacle; None when it breaks a rule."""
    cfg = ctx.cfg
    radius = rng.uniform(*cfg.radius_m)
    speed = rng.uniform(*cfg.speed_mps)
    v_c = speed * _direction(kind, rng)
    a0 = _random_unit(rng) * rng.uniform(0.0, cfg.accel_max_mps2)
    maneuvers: tuple[tuple[float, np.ndarray], ...] = ()
    if maneuvering:
        k = int(rng.integers(cfg.n_maneuvers[0], cfg.n_maneuvers[1] + 1))
        times = np.sort(rng.uniform(0.5, t_c + 1.0, size=k))
        accs = [_random_unit(rng) * rng.uniform(0.0, cfg.maneuver_accel_max_mps2) for _ in times]
        if np.any(np.diff(times) <= 0.0):
            return None
        maneuvers = tuple((float(t), a) for t, a in zip(times, accs, strict=True))

    p_c, speed_c = straight_flight(np.array([t_c]), ctx.goal_distance_m, ctx.cruise_mps,
                                   cfg.straight_accel_mps2, cfg.straight_lag_s)
    rel = v_c - np.array([speed_c[0], 0.0, 0.0])
    offset_dir = rng.normal(size=3)
    if np.linalg.norm(rel) > 1e-9:
        w = _unit(rel)
        offset_dir = offset_dir - np.dot(offset_dir, w) * w
    offset_dir = _unit(offset_dir)
    if mode == "clear":
        miss = radius + rng.uniform(*cfg.clear_separation_m)
    elif mode == "threat":
        miss = rng.uniform(0.0, radius + ctx.margin_m)
    else:
        miss = rng.uniform(0.0, cfg.hit_offset_fraction) * radius
    c_c = p_c[0] + miss * offset_dir

    # Motion is affine in the initial state: fly the accelerations from rest
    # at the origin, then shift so that the centre is at c_c with v_c at t_c.
    free = segments(np.zeros(3), np.zeros(3), a0, maneuvers)
    dp, dv = evaluate(free, np.array([t_c]))
    v0 = v_c - dv[0]
    p0 = c_c - v0 * t_c - dp[0]
    # the vehicle is at the origin at t = 0
    if np.linalg.norm(p0) - radius <= ctx.range_m + _START_CLEARANCE_M:
        return None
    segs = segments(p0, v0, a0, maneuvers)
    centres, vels = evaluate(segs, ctx.times)
    speeds = np.linalg.norm(vels, axis=1)
    lo, hi = cfg.speed_mps
    if speeds.max() > _SPEED_BAND[1] * hi or speeds.min() < _SPEED_BAND[0] * lo:
        return None
    sep = np.linalg.norm(centres - ctx.path, axis=1) - radius
    inside = np.nonzero(sep <= ctx.range_m)[0]
    if inside.size == 0:
        return None
    t_enter = float(ctx.times[inside[0]])
    v_enter = vels[inside[0]]
    if np.dot(v_enter, v_c) < _MAX_TURN_COS * np.linalg.norm(v_enter) * speed:
        return None
    if t_c - t_enter < cfg.min_warning_s:
        return None
    k_min = int(np.argmin(sep))
    min_sep = float(sep[k_min])
    if mode == "clear":
        if min_sep < ctx.margin_m + _CLEAR_MIN_EXTRA_M:
            return None
    elif mode == "threat":
        if min_sep >= ctx.margin_m:
            return None
    elif min_sep >= ctx.body_radius_m:
        return None
    design = ObstacleDesign(
        kind=kind,
        crossing_time_s=round(float(t_c), 3),
        speed_mps=round(float(speed), 3),
        min_separation_m=round(min_sep, 3),
        min_separation_time_s=round(float(ctx.times[k_min]), 3),
        enters_range_s=round(t_enter, 3),
        warning_s=round(float(t_c - t_enter), 3),
        maneuvering=bool(maneuvers),
    )
    motion = ObstacleMotion(radius, p0, v0, a0, maneuvers)
    return motion, design



def _surface_gap(a: ObstacleMotion, b: ObstacleMotion, times: np.ndarray) -> float:
    """Least surface-to-surface distance of two spheres over ``times`` (s), m."""
    d = np.linalg.norm(a.positions(times) - b.positions(times), axis=1)
    return float(d.min() - a.radius - b.radius)


def _gap_times(t_a: float, t_b: float) -> np.ndarray:
    """Times (s) within ``_GAP_WINDOW_S`` of either of two planned crossings."""
    grid = np.arange(-_GAP_WINDOW_S, _GAP_WINDOW_S + 1e-9, _GRID_DT_S)
    times = np.concatenate([t_a + grid, t_b + grid])
    return times[times >= 0.0]


def _plan(
    rng: np.random.Generator, cfg: GeneratorConfig, cls: str, n: int
) -> list[tuple[str, float, float]]:
    """Per obstacle: its single class and the window its crossing time is drawn from, s."""
    lo, hi = cfg.crossing_time_s
    if cls in SINGLE_CLASSES:
        return [(cls, lo, hi)]
    if cls == "maneuvering":
        return [(str(rng.choice(SINGLE_CLASSES)), lo, hi)]
    kinds = URBAN_SPHERE_CLASSES if cls == "urban" else SINGLE_CLASSES
    # Crossings bunched around a common time, the window widening with the
    # count: two spheres a few metres wide cannot cross the same stretch of
    # path at the same time without touching.
    centre = rng.uniform(lo, hi)
    spread = _MULTI_SPREAD_S + _MULTI_SPREAD_PER_OBSTACLE_S * (n - 2)
    w_lo, w_hi = max(lo, centre - spread), min(hi, centre + spread)
    return [(str(rng.choice(kinds)), w_lo, w_hi) for _ in range(n)]


def _footprint_samples(prim: Cylinder | Box, step_m: float = 0.1) -> np.ndarray:
    """Points on the boundary of a primitive's footprint at its mid height, (K, 3), NED."""
    if isinstance(prim, Cylinder):
        k = max(int(2.0 * math.pi * prim.radius / step_m), 16)
        a = np.linspace(0.0, 2.0 * math.pi, k, endpoint=False)
        xy = np.column_stack([prim.base[0] + prim.radius * np.cos(a),
                              prim.base[1] + prim.radius * np.sin(a)])
    else:
        c = prim.corners_xy()
        edges = []
        for i in range(4):
            p, q = c[i], c[(i + 1) % 4]
            k = max(int(np.linalg.norm(q - p) / step_m), 2)
            t = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
            edges.append(p + t * (q - p))
        xy = np.vstack(edges)
    z_top, z_bot = prim.z_range
    return np.column_stack([xy, np.full(len(xy), 0.5 * (z_top + z_bot))])


def _horizontal_gap(a: Cylinder | Box, b: Cylinder | Box) -> float:
    """Horizontal surface distance of two vertical prisms, m (<= 0: footprints
    overlap), from boundary samples every 0.1 m (exact to within about 1 cm)."""
    za, zb = 0.5 * sum(a.z_range), 0.5 * sum(b.z_range)
    sa, sb = _footprint_samples(a), _footprint_samples(b)
    sa[:, 2], sb[:, 2] = zb, za  # at the other's mid height: horizontal distances
    # Both ways, so that a footprint inside the other shows as an overlap.
    return float(min(b.signed_distance(sa).min(), a.signed_distance(sb).min()))


def _urban_primitive(
    rng: np.random.Generator, kind: str, distance: float, ground_z: float
) -> Cylinder | Box:
    """One primitive standing on the flat ground ``ground_z`` (NED z, m) beside the path."""
    x = rng.uniform(6.0, max(distance - 4.0, 6.5))
    y = rng.uniform(-_URBAN_LATERAL_M, _URBAN_LATERAL_M)
    if kind == "pole":
        return Cylinder((x, y, ground_z), rng.uniform(0.15, 0.5), rng.uniform(4.0, 14.0))
    if kind == "wall":
        size = (rng.uniform(3.0, 10.0), rng.uniform(0.3, 0.6), rng.uniform(3.0, 12.0))
        yaw = rng.uniform(0.0, 180.0)
    else:
        size = (rng.uniform(3.0, 8.0), rng.uniform(3.0, 8.0), rng.uniform(4.0, 15.0))
        yaw = rng.uniform(0.0, 90.0)
    return Box((x, y, ground_z - 0.5 * size[2]), size, yaw)


def _urban_statics(
    rng: np.random.Generator, cfg: GeneratorConfig, ctx: _Context, ground_z: float
) -> list[Cylinder | Box] | None:
    """The poles, walls and buildings of an urban encounter; None when the rules fail."""
    counts = {
        "pole": int(rng.integers(cfg.urban_poles[0], cfg.urban_poles[1] + 1)),
        "wall": int(rng.integers(cfg.urban_walls[0], cfg.urban_walls[1] + 1)),
        "box": int(rng.integers(cfg.urban_boxes[0], cfg.urban_boxes[1] + 1)),
    }
    ends = np.array([[0.0, 0.0, 0.0], [ctx.goal_distance_m, 0.0, 0.0]])
    placed: list[Cylinder | Box] = []
    for kind, n in counts.items():
        for _ in range(n):
            for _attempt in range(_URBAN_ATTEMPTS):
                prim = _urban_primitive(rng, kind, ctx.goal_distance_m, ground_z)
                if prim.signed_distance(ends).min() < _URBAN_END_CLEARANCE_M:
                    continue
                if all(_horizontal_gap(prim, q) >= cfg.urban_min_gap_m for q in placed):
                    placed.append(prim)
                    break
            else:
                return None
    if not placed:
        return placed
    # At least one primitive must be avoided: within the margin of the straight path.
    path = ctx.path[:: max(1, int(round(0.1 / (_GRID_DT_S * ctx.cruise_mps))))]
    near = min(float(p.signed_distance(path).min()) for p in placed)
    return placed if near < ctx.margin_m else None


def _clear_of_world(
    motion: ObstacleMotion, world: list[StaticPrimitive], times: np.ndarray
) -> bool:
    """A moving sphere keeps its clearance from every primitive and the ground."""
    if not world:
        return True
    c = motion.positions(times)
    return all(
        float(p.signed_distance(c).min()) - motion.radius >= _URBAN_SPHERE_CLEARANCE_M
        for p in world
    )


def sim_seed_for(seed: int, index: int) -> int:
    """Simulation seed of encounter ``index`` of campaign ``seed`` (uint32)."""
    return int(np.random.SeedSequence([seed, index, 1]).generate_state(1, dtype=np.uint32)[0])


def encounter_id(index: int) -> str:
    """File stem and scenario name of encounter ``index``."""
    return f"enc-{index:05d}"


def generate_encounter(
    rng: np.random.Generator,
    index: int,
    config: GeneratorConfig | None = None,
    faults: FaultConfig | None = None,
    sim_seed: int = 0,
    label: str = "",
    ground_rng: np.random.Generator | None = None,
) -> Encounter:
    """Draw one encounter satisfying the module's design rules.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    index : int
        Encounter number (names it ``enc-NNNNN``).
    config : GeneratorConfig, optional
        Generator parameters (defaults if omitted).
    faults : FaultConfig, optional
        Sensor faults written into the scenario's ``[sensor]``/``[faults]``.
    sim_seed : int
        Simulation seed recorded in the file's notes.
    label : str
        Extra text for the notes (e.g. the campaign's seed).
    ground_rng : numpy.random.Generator, optional
        Source of the ground depth (``config.ground_z_m``, and
        ``urban_ground_z_m`` for an urban encounter), kept apart from ``rng``
        so that the ground changes no other draw; default ``rng`` itself.

    Returns
    -------
    Encounter

    Raises
    ------
    GenerationError
        When the rules cannot be met (e.g. incompatible ranges).
    """
    cfg = config or GeneratorConfig()
    faults = faults or FaultConfig()
    cls = str(rng.choice(cfg.classes))
    clear = bool(rng.random() < cfg.clear_fraction)
    # the parameters every encounter flies (the scenario's): the design rules use them
    params = faults.encounter_params()
    range_m = params.sensor.range_m
    margin = params.tracking.safety_margin_m
    body_radius = params.vehicle.body_radius_m
    cruise = params.control.cruise_speed_mps
    n_obs = 1
    if cls == "multi_threat":
        n_obs = int(rng.integers(cfg.n_obstacles[0], cfg.n_obstacles[1] + 1))
    elif cls == "urban":
        n_obs = int(rng.integers(cfg.urban_spheres[0], cfg.urban_spheres[1] + 1))
    g_rng = rng if ground_rng is None else ground_rng
    ground_z = None
    if cfg.ground_z_m is not None:
        ground_z = float(g_rng.uniform(*cfg.ground_z_m))
    elif cls == "urban":
        ground_z = float(g_rng.uniform(*cfg.urban_ground_z_m))
    ground = None if ground_z is None else GroundPlane(ground_z)
    statics: list[Cylinder | Box] = []
    for _ in range(_RESTARTS):
        distance = float(rng.uniform(*cfg.goal_distance_m))
        t_arr = straight_arrival_time(
            distance, cruise, cfg.straight_accel_mps2, cfg.straight_lag_s
        )
        times = np.arange(0.0, t_arr + 1e-9, _GRID_DT_S)
        path, _ = straight_flight(
            times, distance, cruise, cfg.straight_accel_mps2, cfg.straight_lag_s
        )
        ctx = _Context(cfg, distance, cruise, range_m, margin, body_radius, times, path, t_arr)
        world: list[StaticPrimitive] = []
        if cls == "urban":
            drawn = _urban_statics(rng, cfg, ctx, ground_z)
            if drawn is None:
                continue
            statics = drawn
            world = [ground, *statics]
        plan = _plan(rng, cfg, cls, n_obs)
        motions: list[ObstacleMotion] = []
        designs: list[ObstacleDesign] = []
        for j, (kind, t_lo, t_hi) in enumerate(plan):
            mode = "clear" if clear else ("hit" if j == 0 else "threat")
            t_hi = min(t_hi, t_arr - 1.0)
            if t_hi < t_lo:
                break
            maneuvering = cls == "maneuvering" or bool(rng.random() < cfg.maneuvering_fraction)
            found = None
            for _attempt in range(_ATTEMPTS_PER_OBSTACLE):
                t_c = rng.uniform(t_lo, t_hi)
                draw = _sample_obstacle(rng, ctx, kind, t_c, mode, maneuvering)
                if draw is None:
                    continue
                if world and not _clear_of_world(draw[0], world, times):
                    continue
                if all(
                    _surface_gap(draw[0], m, _gap_times(t_c, d.crossing_time_s))
                    >= cfg.min_obstacle_gap_m
                    for m, d in zip(motions, designs, strict=True)
                ):
                    found = draw
                    break
            if found is None:
                break
            motions.append(found[0])
            designs.append(found[1])
        if len(motions) == len(plan):
            break
    else:
        raise GenerationError(
            f"encounter {index} ({cls}{', clear' if clear else ''}): no draw met the design "
            "rules; widen the speed, radius, crossing-time or goal-distance ranges"
        )

    enc_id = encounter_id(index)
    notes = _notes(enc_id, cls, clear, sim_seed, designs, label, ground_z, statics)
    scen = Scenario(
        name=enc_id,
        duration_s=cfg.duration_s,
        uav_position=np.zeros(3),
        goal=np.array([distance, 0.0, 0.0]),
        obstacles=tuple(motions),
        params=params,
        description=f"campaign encounter {index}: {cls}{' (clear near miss)' if clear else ''}",
        notes=notes,
        statics=() if ground is None else (ground, *statics),
    )
    return Encounter(
        index=index,
        id=enc_id,
        encounter_class=cls,
        clear=clear,
        sim_seed=sim_seed,
        toml=scenario_to_toml(scen),
        goal_distance_m=distance,
        obstacles=tuple(designs),
    )


def _notes(
    enc_id: str,
    cls: str,
    clear: bool,
    sim_seed: int,
    designs: list[ObstacleDesign],
    label: str,
    ground_z: float | None = None,
    statics: list[Cylinder | Box] | None = None,
) -> str:
    kind = "clear near miss" if clear else "collision course"
    parts = [f"Generated by tubeavoid.campaign{(' ' + label) if label else ''}: {cls}, {kind}."]
    if ground_z is not None:
        parts.append(f"Flat ground {round(ground_z, 3)} m below the start.")
    if statics:
        n_pole = sum(isinstance(p, Cylinder) for p in statics)
        parts.append(f"{n_pole} poles and {len(statics) - n_pole} walls or buildings.")
    for j, d in enumerate(designs):
        parts.append(
            f"Obstacle {j} ({d.kind}{', maneuvering' if d.maneuvering else ''}): planned "
            f"crossing {d.crossing_time_s} s, straight-flight min separation "
            f"{d.min_separation_m} m at {d.min_separation_time_s} s, enters sensor range at "
            f"{d.enters_range_s} s."
        )
    parts.append(f"Rerun alone: tubeavoid run {enc_id}.toml --algorithm tube --seed {sim_seed}")
    return " ".join(parts)


def generate_encounters(
    n: int,
    seed: int,
    config: GeneratorConfig | None = None,
    faults: FaultConfig | None = None,
) -> list[Encounter]:
    """Encounters ``0 .. n-1`` of campaign ``seed``.

    Encounter ``i`` depends only on ``seed``, ``i`` and the configuration,
    not on ``n``: a shorter campaign is a prefix of a longer one.
    """
    if n < 0 or seed < 0:
        raise ValueError("n and seed must be >= 0")
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, 0])
        out.append(
            generate_encounter(
                rng, i, config, faults, sim_seed=sim_seed_for(seed, i), label=f"seed {seed}",
                ground_rng=np.random.default_rng([seed, i, 2]),
            )
        )
    return out
