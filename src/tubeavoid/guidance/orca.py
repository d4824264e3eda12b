"""Peer: ORCA-3D (optimal reciprocal collision avoidance in three dimensions).

All vectors NED world frame, SI units; times in seconds after now.

This is RVO2-3D's agent step (van den Berg, Guy, Lin, Manocha, "Reciprocal
n-body collision avoidance", ISRR 2009; the RVO2-3D library) reimplemented in
plain Python, with two changes of setting, not of algorithm:

* The vehicle is a point and each obstacle a sphere of radius r_s (the 2 m
  margin included), so RVO2's combined radius is r_s.
* Obstacles do not cooperate: the vehicle takes the share ``responsibility``
  of each ORCA half-space's correction u (1 by default, the whole of it;
  RVO2 takes 0.5, each agent half). The half-space of obstacle j is
  ``n_j . (v - (v_now + responsibility u_j)) >= 0``.

One call = one sensor step:

1. Threat screen: the shared eq. (4) test of
   :func:`~tubeavoid.guidance.prediction.screen_threats`, as for the tube, the
   cone and the VO sampler. No threat: ``avoid`` False, fly to the goal.
2. Preferred velocity: :func:`~tubeavoid.guidance.vo.preferred_velocity`
   (cruise speed toward the goal, slowing with the position loop's gain).
3. One ORCA half-space per obstacle (every obstacle given, threatening or
   not; RVO2's neighbour search has nothing to cut: the tracks are already
   limited to the 20 m LiDAR range), in increasing distance (RVO2's neighbour
   order), from the obstacle's **current position and velocity** only. ORCA is
   a velocity-space method for constant velocities over the time horizon;
   the estimate's acceleration is not used here (it is used by the threat
   screen, which decides whether to avoid at all). Per obstacle, as RVO2:
   outside r_s, u is the shortest change of the relative velocity that puts
   it on the boundary of the velocity obstacle truncated at ``tau`` (the cut-off
   sphere or the cone); inside r_s, the relative velocity that leaves r_s
   within one ``time_step_s``.
4. The linear program, RVO2's: ``linear_program3`` (3-D, incremental, the
   point of the half-spaces inside the max-speed sphere closest to the
   preferred velocity; it calls ``linear_program2`` on a plane and
   ``linear_program1`` on a line). If it fails (no velocity satisfies every
   half-space), ``linear_program4`` finds the velocity that minimises the
   largest violation of the half-spaces (RVO2's 3-D fallback),
   ``fallback="least_violation"``.
5. The velocity v becomes the aiming point ``p + v L``.

The decision's ``candidates`` hold the one aiming point (the LP has no
sampled candidates), ``n_pruned`` is the number of half-spaces the preferred
velocity violates, and ``source_index`` (also ``candidate_source[0]``) the
obstacle whose half-space binds the chosen velocity most (the least, or most
negative, slack ``n_j . (v - point_j)``).

Arithmetic: the functions work on 3-tuples of scalars in the order RVO2-3D
evaluates them, so that with ``float32=True`` (numpy float32 scalars, as
RVO2's ``float``) the result follows the library's own rounding; the avoider
runs float64. The constant ``RVO_EPSILON`` (1e-5) is RVO2's.

Where RVO2 divides zero by zero, a fixed choice is made instead (RVO2 would
return NaN): a relative velocity pointing exactly at the obstacle's centre
(the head-on case, every point of a circle is a closest boundary point) takes
the generator toward ``d1`` of the tube's fixed basis (up for a line of sight
along +x), see ``_head_on_normal``; in the collision branch a zero w takes the
direction away from the centre (up at the centre itself). A slightly negative
discriminant in the cone projection (rounding at tangency) is taken as zero.

Reference check (tests/unit/test_guidance_orca.py, RVO2-3D through the
``jt-pyrvo23d`` wheels, import ``rvo23d``, responsibility 0.5, 3000 random
cases of 1-10 reciprocal neighbours, 363 of them infeasible): with
``float32=True`` every velocity equals RVO2's bit for bit; the float64
velocity differs by at most 1.85 times RVO2's own change under one-ulp input
perturbations (worst 4.6e-4 m/s, near-head-on cases where float32 loses
half its digits in the cone projection's square root).

Cost: plain Python on tuples (numpy small-array overhead would dominate), about
0.15 ms per decision with one obstacle, 0.4 ms with ten
(benchmarks/bench_guidance.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from tubeavoid.guidance.prediction import screen_threats
from tubeavoid.guidance.selection import basis_components
from tubeavoid.guidance.vo import preferred_velocity
from tubeavoid.params import ORCAParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

__all__ = [
    "RVO_EPSILON",
    "OrcaPlane",
    "OrcaSolution",
    "orca_planes",
    "linear_program3",
    "linear_program4",
    "orca_velocity",
    "orca_aiming_point",
]

RVO_EPSILON = 1e-5
"""RVO2-3D's "sufficiently small positive number", used on squared lengths of
unit-vector products (parallel planes and lines)."""

HEAD_ON_TOLERANCE = 1e-6
"""Below this fraction of the relative speed, the cone projection's w counts
as zero (relative velocity straight at the centre; see ``_head_on_normal``).
Exactly head-on, w is the square root of a rounded zero discriminant times
|p| / d^2: about sqrt(2^-52) = 1.5e-8 of the relative speed, so 1e-6 catches
it with a margin of 70 while leaving any direction resolved above 1e-6 rad to
RVO2's formula."""

Vec = tuple


@dataclass(frozen=True)
class OrcaPlane:
    """An ORCA half-space ``normal . (v - point) >= 0`` in velocity space.

    Attributes
    ----------
    point : tuple of 3 floats
        A velocity on the plane, NED, m/s.
    normal : tuple of 3 floats
        Unit normal into the permitted side, NED.
    """

    point: Vec
    normal: Vec


@dataclass(frozen=True)
class OrcaSolution:
    """Result of :func:`orca_velocity`.

    Attributes
    ----------
    velocity : ndarray, shape (3,)
        The ORCA velocity, NED, m/s.
    planes : tuple of OrcaPlane
        The half-spaces, in the order used (increasing distance).
    order : ndarray, shape (n,), int
        Obstacle index of each plane.
    feasible : bool
        linear_program3 succeeded (no fallback).
    branches : tuple of str
        Per plane, how it was built: "cutoff", "cone" or "collision".
    """

    velocity: np.ndarray
    planes: tuple[OrcaPlane, ...]
    order: np.ndarray
    feasible: bool
    branches: tuple[str, ...]


class _Arith:
    """Scalar type of the computation: float64 (Python float) or float32."""

    __slots__ = ("cast", "sqrt", "eps")

    def __init__(self, cast: Callable, sqrt: Callable):
        self.cast, self.sqrt, self.eps = cast, sqrt, cast(RVO_EPSILON)


_F64 = _Arith(float, math.sqrt)
_F32 = _Arith(np.float32, np.sqrt)


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _mul(s, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def _dot(a: Vec, b: Vec):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _div(a: Vec, s) -> Vec:
    inv = 1 / s  # RVO2's Vector3 divides by multiplying with the inverse
    return (a[0] * inv, a[1] * inv, a[2] * inv)


def _unit(a: Vec, ar: _Arith) -> Vec:
    return _div(a, ar.sqrt(_dot(a, a)))


def _violation(plane: OrcaPlane, v: Vec):
    """``normal . (point - v)``: positive when v is outside the half-space."""
    return _dot(plane.normal, _sub(plane.point, v))


def _plane(
    rel_pos: Vec, rel_vel: Vec, v_now: Vec, radius, inv_tau, inv_dt, resp, ar: _Arith
) -> tuple[OrcaPlane, str]:
    """ORCA half-space of one obstacle (RVO2-3D's Agent::computeNewVelocity).

    ``rel_pos`` = obstacle minus UAV position, ``rel_vel`` = UAV minus obstacle
    velocity; ``radius`` the combined radius (r_s for a point vehicle).
    """
    dist_sq = _dot(rel_pos, rel_pos)
    r_sq = radius * radius
    if dist_sq > r_sq:
        w = _sub(rel_vel, _mul(inv_tau, rel_pos))  # from the cut-off centre
        w_sq = _dot(w, w)
        dp = _dot(w, rel_pos)
        if dp < 0 and dp * dp > r_sq * w_sq:
            # Closest boundary point on the cut-off sphere (radius r / tau).
            w_len = ar.sqrt(w_sq)
            unit = _div(w, w_len)
            u = _mul(radius * inv_tau - w_len, unit)
            branch = "cutoff"
        else:
            # Closest boundary point on the cone: the relative velocity minus
            # the multiple t of rel_pos that puts it on a generator.
            a = dist_sq
            b = _dot(rel_pos, rel_vel)
            cr = _cross(rel_pos, rel_vel)
            c = _dot(rel_vel, rel_vel) - _dot(cr, cr) / (dist_sq - r_sq)
            disc = b * b - a * c
            t = (b + ar.sqrt(disc if disc > 0 else ar.cast(0))) / a
            w = _sub(rel_vel, _mul(t, rel_pos))
            w_len = ar.sqrt(_dot(w, w))
            if w_len > HEAD_ON_TOLERANCE * ar.sqrt(_dot(rel_vel, rel_vel)):
                unit = _div(w, w_len)
            else:
                unit = _head_on_normal(rel_pos, radius, ar)
            u = _mul(radius * t - w_len, unit)
            branch = "cone"
    else:
        # Inside r_s: leave it within one time step.
        w = _sub(rel_vel, _mul(inv_dt, rel_pos))
        w_len = ar.sqrt(_dot(w, w))
        unit = _div(w, w_len) if w_len > 0 else _away(rel_pos, ar)
        u = _mul(radius * inv_dt - w_len, unit)
        branch = "collision"
    return OrcaPlane(point=_add(v_now, _mul(resp, u)), normal=unit), branch


def _head_on_normal(rel_pos: Vec, radius, ar: _Arith) -> Vec:
    """Cone normal when the relative velocity points at the centre (w = 0).

    The relative velocity is then the centre of a sphere tangent to the cone
    along a whole circle, and every point of that circle is a closest boundary
    point (RVO2 divides 0 by 0 here). The one taken is fixed: toward
    ``d1`` of :func:`~tubeavoid.guidance.selection.basis_components` of the
    line of sight (for a line of sight along +x, up), the normal being
    perpendicular to that cone generator: ``cos(theta) d1 - sin(theta) axis``
    with ``sin(theta) = r / d``.
    """
    d = ar.sqrt(_dot(rel_pos, rel_pos))
    axis = _div(rel_pos, d)
    d1, _ = basis_components(np.array([[float(x)] for x in axis]))
    sin_t = radius / d
    cos_t = ar.sqrt(1 - sin_t * sin_t)
    e = tuple(ar.cast(x) for x in d1[:, 0])
    return _sub(_mul(cos_t, e), _mul(sin_t, axis))


def _away(rel_pos: Vec, ar: _Arith) -> Vec:
    """Unit vector away from the obstacle (degenerate w = 0); up (-z) at its centre."""
    n = ar.sqrt(_dot(rel_pos, rel_pos))
    if n > 0:
        return _mul(-1 / n, rel_pos)
    return (ar.cast(0), ar.cast(0), ar.cast(-1))


def _lp1(planes, plane_no, line_point, line_dir, radius, opt, direction_opt, ar):
    """1-D LP on a line inside the speed sphere and planes[:plane_no]; None if empty."""
    dp = _dot(line_point, line_dir)
    disc = dp * dp + radius * radius - _dot(line_point, line_point)
    if disc < 0:
        return None  # the speed sphere misses the line
    s = ar.sqrt(disc)
    t_left, t_right = -dp - s, -dp + s
    for i in range(plane_no):
        num = _dot(_sub(planes[i].point, line_point), planes[i].normal)
        den = _dot(line_dir, planes[i].normal)
        if den * den <= ar.eps:
            if num > 0:
                return None  # parallel and outside
            continue
        t = num / den
        if den >= 0:
            t_left = max(t_left, t)
        else:
            t_right = min(t_right, t)
        if t_left > t_right:
            return None
    if direction_opt:
        t = t_right if _dot(opt, line_dir) > 0 else t_left
    else:
        t = _dot(line_dir, _sub(opt, line_point))
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return _add(line_point, _mul(t, line_dir))


def _lp2(planes, plane_no, radius, opt, direction_opt, ar):
    """2-D LP on planes[plane_no] inside the speed sphere and planes[:plane_no]."""
    pl = planes[plane_no]
    plane_dist = _dot(pl.point, pl.normal)
    plane_dist_sq = plane_dist * plane_dist
    radius_sq = radius * radius
    if plane_dist_sq > radius_sq:
        return None  # the speed sphere misses the plane
    plane_radius_sq = radius_sq - plane_dist_sq
    centre = _mul(plane_dist, pl.normal)
    if direction_opt:
        proj = _sub(opt, _mul(_dot(opt, pl.normal), pl.normal))
        proj_sq = _dot(proj, proj)
        if proj_sq <= ar.eps:
            result = centre
        else:
            result = _add(centre, _mul(ar.sqrt(plane_radius_sq / proj_sq), proj))
    else:
        result = _add(opt, _mul(_dot(_sub(pl.point, opt), pl.normal), pl.normal))
        if _dot(result, result) > radius_sq:
            off = _sub(result, centre)
            result = _add(centre, _mul(ar.sqrt(plane_radius_sq / _dot(off, off)), off))
    for i in range(plane_no):
        if _violation(planes[i], result) > 0:
            cr = _cross(planes[i].normal, pl.normal)
            if _dot(cr, cr) <= ar.eps:
                return None  # parallel: plane i excludes plane_no entirely
            line_dir = _unit(cr, ar)
            line_normal = _cross(line_dir, pl.normal)
            k = _dot(_sub(planes[i].point, pl.point), planes[i].normal) / _dot(
                line_normal, planes[i].normal
            )
            line_point = _add(pl.point, _mul(k, line_normal))
            result = _lp1(planes, i, line_point, line_dir, radius, opt, direction_opt, ar)
            if result is None:
                return None
    return result


def _lp3(planes, radius, opt, direction_opt, ar):
    """3-D LP: returns (result, index of the failing plane or len(planes))."""
    if direction_opt:
        result = _mul(radius, opt)  # opt is a unit direction here
    elif _dot(opt, opt) > radius * radius:
        result = _mul(radius, _unit(opt, ar))
    else:
        result = opt
    for i in range(len(planes)):
        if _violation(planes[i], result) > 0:
            new = _lp2(planes, i, radius, opt, direction_opt, ar)
            if new is None:
                return result, i
            result = new
    return result, len(planes)


def _lp4(planes, begin, radius, result, ar):
    """Least largest violation of the planes (RVO2's 3-D fallback)."""
    distance = ar.cast(0)
    for i in range(begin, len(planes)):
        pi = planes[i]
        if _violation(pi, result) > distance:
            proj = []
            for j in range(i):
                pj = planes[j]
                cr = _cross(pj.normal, pi.normal)
                if _dot(cr, cr) <= ar.eps:
                    if _dot(pi.normal, pj.normal) > 0:
                        continue  # same direction: plane j is implied
                    point = _mul(ar.cast(0.5), _add(pi.point, pj.point))
                else:
                    line_normal = _cross(cr, pi.normal)
                    k = _dot(_sub(pj.point, pi.point), pj.normal) / _dot(line_normal, pj.normal)
                    point = _add(pi.point, _mul(k, line_normal))
                proj.append(OrcaPlane(point=point, normal=_unit(_sub(pj.normal, pi.normal), ar)))
            new, fail = _lp3(proj, radius, pi.normal, True, ar)
            if fail == len(proj):
                result = new
            # else: rounding only (the current result is feasible); keep it.
            distance = _violation(pi, result)
    return result


def linear_program3(
    planes: Sequence[OrcaPlane], max_speed: float, pref_velocity: Sequence[float]
) -> tuple[np.ndarray, int]:
    """RVO2-3D's linearProgram3: the velocity closest to ``pref_velocity``
    within the half-spaces and ``|v| <= max_speed``.

    Returns
    -------
    velocity : ndarray, shape (3,)
        The optimum if feasible, else the optimum of the planes before the
        failing one, NED, m/s.
    fail : int
        Index of the plane where it failed, ``len(planes)`` on success.
    """
    res, fail = _lp3(list(planes), float(max_speed), tuple(map(float, pref_velocity)), False,
                     _F64)
    return np.array(res, dtype=float), fail


def linear_program4(
    planes: Sequence[OrcaPlane], begin: int, max_speed: float, velocity: Sequence[float]
) -> np.ndarray:
    """RVO2-3D's linearProgram4: from ``velocity`` (linear_program3's result)
    and the failing plane ``begin``, the velocity within ``|v| <= max_speed``
    that minimises the largest violation of the half-spaces, NED, m/s."""
    res = _lp4(list(planes), begin, float(max_speed), tuple(map(float, velocity)), _F64)
    return np.array(res, dtype=float)


def orca_planes(
    position: np.ndarray,
    velocity: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    R: np.ndarray,
    time_horizon: float,
    time_step: float,
    responsibility: float,
    float32: bool = False,
) -> tuple[tuple[OrcaPlane, ...], np.ndarray, tuple[str, ...]]:
    """ORCA half-spaces of the obstacles, in increasing distance.

    Parameters
    ----------
    position, velocity : array_like, shape (3,)
        UAV position (m) and velocity (m/s), NED.
    P, V : ndarray, shape (n, 3)
        Obstacle positions (m) and velocities (m/s), NED.
    R : ndarray, shape (n,)
        Combined radii (r_s for a point vehicle), m.
    time_horizon, time_step : float
        tau (s) and the collision-branch step (s).
    responsibility : float
        Share of u the vehicle takes (RVO2: 0.5).
    float32 : bool
        Compute in float32 (RVO2's arithmetic), for the reference check.

    Returns
    -------
    planes : tuple of OrcaPlane
    order : ndarray, shape (n,), int
        Obstacle index of each plane.
    branches : tuple of str
        "cutoff", "cone" or "collision" per plane.
    """
    ar = _F32 if float32 else _F64
    cast = ar.cast
    r = tuple(cast(x) for x in np.asarray(position, float))
    v = tuple(cast(x) for x in np.asarray(velocity, float))
    P = np.asarray(P, float).reshape(-1, 3)
    V = np.asarray(V, float).reshape(-1, 3)
    R = np.asarray(R, float).reshape(-1)
    rel = [_sub(tuple(cast(x) for x in p), r) for p in P]
    dist_sq = [_dot(x, x) for x in rel]
    order = np.array(sorted(range(len(rel)), key=lambda j: (dist_sq[j], j)), dtype=int)
    inv_tau = 1 / cast(time_horizon)
    inv_dt = 1 / cast(time_step)
    resp = cast(responsibility)
    planes, branches = [], []
    for j in order:
        rel_vel = _sub(v, tuple(cast(x) for x in V[j]))
        plane, branch = _plane(rel[j], rel_vel, v, cast(R[j]), inv_tau, inv_dt, resp, ar)
        planes.append(plane)
        branches.append(branch)
    return tuple(planes), order, tuple(branches)


def orca_velocity(
    position: np.ndarray,
    velocity: np.ndarray,
    pref_velocity: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    R: np.ndarray,
    max_speed: float,
    time_horizon: float,
    time_step: float,
    responsibility: float = 1.0,
    float32: bool = False,
) -> OrcaSolution:
    """ORCA velocity of one agent (RVO2-3D's Agent::computeNewVelocity).

    Parameters
    ----------
    position, velocity, pref_velocity : array_like, shape (3,)
        UAV position (m), current and preferred velocity (m/s), NED.
    P, V : ndarray, shape (n, 3)
        Obstacle positions (m) and velocities (m/s), NED (no acceleration:
        ORCA assumes constant velocities over the horizon).
    R : ndarray, shape (n,)
        Combined radii, m (r_s for a point vehicle).
    max_speed : float
        Radius of the LP's speed sphere, m/s.
    time_horizon, time_step : float
        tau and the collision-branch step, s.
    responsibility : float
        Share of each correction the vehicle takes: 1 non-cooperative, 0.5
        RVO2's reciprocal default.
    float32 : bool
        Compute in float32 scalars as RVO2 does (reference check only).

    Returns
    -------
    OrcaSolution
    """
    ar = _F32 if float32 else _F64
    planes, order, branches = orca_planes(
        position, velocity, P, V, R, time_horizon, time_step, responsibility, float32
    )
    opt = tuple(ar.cast(x) for x in np.asarray(pref_velocity, float))
    radius = ar.cast(max_speed)
    plist = list(planes)
    res, fail = _lp3(plist, radius, opt, False, ar)
    if fail < len(plist):
        res = _lp4(plist, fail, radius, res, ar)
    return OrcaSolution(
        velocity=np.array([float(x) for x in res]),
        planes=planes,
        order=order,
        feasible=fail == len(plist),
        branches=branches,
    )


def orca_aiming_point(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: ORCAParams | None = None,
) -> GuidanceDecision:
    """Aiming point of ORCA-3D against non-cooperative obstacles.

    Parameters
    ----------
    uav_position, uav_velocity : array_like, shape (3,)
        UAV position (m) and velocity (m/s) now, NED.
    goal : array_like, shape (3,)
        Goal point, NED, m.
    obstacles : sequence of ObstacleEstimate
        Obstacle estimates now (NED, SI; radius r_s with the margin; the
        vehicle is a point against r_s; acceleration only enters the threat
        screen). May be empty.
    params : ORCAParams, optional
        ORCA parameters.

    Returns
    -------
    GuidanceDecision
        ``avoid`` False and ``aiming_point`` None when eq. (4) finds no
        threat. Otherwise ``aiming_point = p + v L`` for the ORCA velocity v
        (also the single row of ``candidates``, ``chosen_index`` 0), the
        threatening obstacles and their t1, ``n_pruned`` (half-spaces the
        preferred velocity violates), ``source_index`` (the obstacle binding v
        most) and ``fallback`` ("least_violation" when the LP was infeasible
        and linear_program4 was used, else None).

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes or non-positive radii, naming the
        offending argument.
    """
    prm = (ORCAParams() if params is None else params).resolved()
    screened = screen_threats(
        uav_position, uav_velocity, goal, obstacles, prm.detect_step, prm.detect_horizon
    )
    if screened is None:
        return GuidanceDecision(avoid=False, aiming_point=None)
    r, v, g, P, V, _A, R, t1_all, threat = screened
    v_pref = preferred_velocity(r, g, prm.v_pref_mps, prm.goal_gain_per_s)
    sol = orca_velocity(
        r, v, v_pref, P, V, R, prm.v_pref_mps, prm.time_horizon_s, prm.time_step_s,
        prm.responsibility,
    )
    vt = tuple(sol.velocity)
    slack = [-_violation(pl, vt) for pl in sol.planes]
    source = int(sol.order[int(np.argmin(slack))])
    pref = tuple(v_pref)
    n_violated = sum(_violation(pl, pref) > 0 for pl in sol.planes)
    aim = r + prm.lead_time_s * sol.velocity
    return GuidanceDecision(
        avoid=True,
        aiming_point=aim,
        threat_indices=tuple(int(j) for j in threat),
        t1=tuple(float(t1_all[j]) for j in threat),
        candidates=aim[None, :].copy(),
        candidate_source=np.array([source]),
        n_pruned=int(n_violated),
        source_index=source,
        fallback=None if sol.feasible else "least_violation",
        chosen_index=0,
    )

