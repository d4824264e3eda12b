"""Bounding-tube aiming point (paper Sec. III, Tables 1 and 2).

All vectors NED world frame, SI units; times in seconds after the decision
time t0.

Algorithm (one call = one sensor step of Table 2):

1. Collision test, eqs. (2)-(4): every obstacle is sampled on 0:t_d:T_d; an
   obstacle threatens when the UAV (constant velocity) comes within r_s of it;
   t1 is the first such grid time.
2. Candidates of each threatening obstacle: the nominal circle of eqs.
   (5)-(10) and the circles of the bounding tube over
   ``[max(t1 - Dt_b, 0), t1 + Dt_b]`` at step t_p (Sec. III-B). The
   candidates of all threatening obstacles are pooled (Table 2).
3. Selection, eqs. (11)-(14): rank by distance to the goal d_s and return the
   first candidate whose straight flight at v_avg stays farther than r_s from
   EVERY obstacle (threatening or not) on [0, t_go].

Which circles form the tube. Sec. III-B says the tube circle at
``t1 + Dt_p`` follows eq. (10) "with r_c replaced by r_e(Dt_p, t1)" and d1, d2
perpendicular to the predicted velocity at that time. We read this
literally: each tube circle is the great circle of the predicted sphere at
``t1 + Dt_p`` in the plane normal to its predicted velocity, without the
offset l of eqs. (8)-(9). Reasons: (a) it is what the text says; (b) for a
sphere of radius r_s whose centre moves along c(t), the boundary of the swept
volume (a canal surface, apart from its two end caps) is the union of
exactly these circles, the points of sphere(t) where
``(x - c(t)) . c'(t) = 0``; so the candidates are on "the external surface
of the bounding tube" as Sec. III-B defines it, also when the obstacle
accelerates (where the path bends tighter than r_s some of them fall inside
the tube, and the pruning rejects them), whereas an offset circle of an
accelerating obstacle is on a local tangent cylinder that may cut into the
tube; (c) for
straight-line motion both readings put every candidate on the same cylinder
of radius r_s around the path, so nothing is lost. The nominal circle of
eqs. (8)-(10) (with the offset l, as the paper defines it for t1) is added
to the pool as well: the tube is meant to "place more candidate points
around the nominal set", not to replace it.

Cases the paper leaves open, and what is done here:

* Predicted obstacle speed below ``TubeParams.min_obstacle_speed`` (no
  meaningful normal for eq. 10): the circle's normal is the line of sight
  from the predicted centre to the UAV, and eqs. (8)-(9) are applied with
  that normal (eta = 0, l = r_s): the circle of radius r_s in the plane
  tangent to the sphere at the point facing the UAV. A straight flight from
  the UAV (distance d > r_s from the centre) to any of its points passes the
  centre at ``r_s d / sqrt((d - r_s)^2 + r_s^2) > r_s``, whereas a great
  circle normal to the line of sight would be unreachable without entering
  the sphere. When the whole tube is that slow, the obstacle is treated as
  static and only the nominal circle is kept (the tube circles would all be
  copies of it). A chosen point from such a circle is reported with
  ``fallback="los_normal"``.
* The UAV already inside some r_s (t1 = 0): no straight flight can pass the
  check, so the aiming point leads radially out of the containing sphere(s)
  (:func:`~tubeavoid.guidance.selection.escape_point`), ``fallback="escape"``.
* Every candidate pruned: the candidate whose checked flight has the largest
  minimum clearance (the least predicted penetration of any r_s, exact, over
  the same samples as the check) is chosen, ``fallback="max_clearance"``;
  ties within 1e-9 m go to the lower d_s rank. That flight is then compared
  with holding position (aiming point = the UAV's position, so the position
  loop brakes) over the same time window; if holding keeps the larger
  predicted clearance, the UAV holds, ``fallback="hold"``. So the fallback
  steers into an r_s only when every candidate flight and holding position
  are predicted to enter one, and then takes the least penetration.
* Goal inside an obstacle's tube: nothing special is needed; ranking by d_s
  selects the tube surface nearest the goal and the check rejects flights
  through the tube. It is covered by a test.

Tie-break: d_s is rounded to 1 micrometre and ties go to the lowest candidate
index. Candidates are generated obstacle by obstacle in input order, nominal
circle first, then the tube circles in increasing time, each circle from
phi = 0 upwards, phi = 0 being along d1 of the fixed, branch-free basis of
:func:`~tubeavoid.guidance.selection.basis_components` (for a circle normal
to +x, d1 = -z, up; normal to -x, d1 = +z, down). So a symmetric encounter
always resolves the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from tubeavoid.guidance.prediction import (
    as_vector3,
    predict_obstacle_position,
    screen_threats,
)
from tubeavoid.guidance.selection import (
    MAX_KEY,
    CheckVerdict,
    FlightChecker,
    basis_of,
    escape_point,
    first_passing,
    rank_key,
    ranking_keys,
    scratch,
)
from tubeavoid.params import TubeParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

__all__ = [
    "D_S_QUANTUM_M",
    "CircleSet",
    "phi_grid",
    "nominal_circle",
    "tube_candidates",
    "tube_aiming_point",
]

D_S_QUANTUM_M = 1e-6
"""Resolution at which two goal distances d_s (eq. 11) count as a tie, m."""


@dataclass(frozen=True)
class CircleSet:
    """Aiming-point candidates, circle by circle.

    Attributes
    ----------
    points : ndarray, shape (K, n_phi, 3)
        Candidates, NED, m.
    centres : ndarray, shape (K, 3)
        Circle centres, NED, m.
    normals : ndarray, shape (K, 3)
        Unit circle normals, NED.
    radii : ndarray, shape (K,)
        Circle radii (r_s of the source obstacle), m.
    times : ndarray, shape (K,)
        Obstacle prediction time of each circle, s after t0.
    source : ndarray, shape (K,), int
        Index of the obstacle that produced each circle.
    degenerate : ndarray, shape (K,), bool
        The line-of-sight normal replaced the (near-zero) velocity.
    """

    points: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    radii: np.ndarray
    times: np.ndarray
    source: np.ndarray
    degenerate: np.ndarray


@lru_cache(maxsize=1)
def _default_tube() -> TubeParams:
    """The default :class:`TubeParams` (eq. 16), built and validated once (frozen)."""
    return TubeParams()


def phi_grid(n_phi: int) -> np.ndarray:
    """Uniform grid of ``n_phi`` angles over [0, 2 pi), rad (eq. 10)."""
    return np.arange(n_phi) * (2.0 * np.pi / n_phi)


class _Circles:
    """Circles of several obstacles, component-major (3, K) geometry."""

    __slots__ = ("centres", "normals", "radii", "times", "owner", "slow", "d1", "d2")

    def __init__(self, centres, normals, radii, times, owner, slow, d1, d2):
        self.centres, self.normals, self.radii = centres, normals, radii
        self.times, self.owner, self.slow = times, owner, slow
        self.d1, self.d2 = d1, d2  # scaled to r_s (eq. 10)

    def points(self, n_phi: int) -> np.ndarray:
        """Eq. (10) for every circle, component-major (3, K, n_phi) (through
        :meth:`candidates`, which reuses the thread's d_s and key work arrays)."""
        return self.candidates(n_phi, np.zeros(3))[0].reshape(3, -1, n_phi)

    def candidates(
        self,
        n_phi: int,
        goal: np.ndarray,
        owner_ids: np.ndarray | None = None,
        origin: np.ndarray | None = None,
        reach: float = 0.0,
        path_rank: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Eq. (10) for every circle and eq. (11) for every candidate, in one
        compiled pass.

        Parameters
        ----------
        n_phi : int
            Candidates per circle.
        goal : ndarray, shape (3,)
            Goal, NED, m.
        owner_ids : ndarray of int, shape (m,), optional
            Obstacle index reported for each circle owner (default: the owner).
        origin : ndarray, shape (3,), optional
            With ``reach`` > 0: candidates nearer than ``reach`` (m) to
            ``origin`` (NED, m) are moved out to that distance along their
            direction from it, after d_s (tube-safe's look-ahead).
        reach : float
            See ``origin``, m; 0 moves nothing.
        path_rank : bool
            Rank by the length of the flight through each (moved) candidate,
            ``|c - origin| + |goal - c|`` (tube-safe's ``ranking = "path"``),
            instead of eq. (11); needs ``origin``.

        Returns
        -------
        cand : ndarray, shape (3, K * n_phi)
            Candidates, component-major, circle by circle, NED, m.
        d_s : ndarray, shape (K * n_phi,)
            Their goal distances (of the points before any move), or with
            ``path_rank`` their flight lengths, m; a work
            array of the selection (:func:`~tubeavoid.guidance.selection.scratch`),
            valid until the next call.
        source : ndarray of int, shape (K * n_phi,)
            Obstacle of each candidate.
        keys : ndarray of int64, shape (K * n_phi,)
            :func:`~tubeavoid.guidance.selection.ranking_keys` of ``d_s`` with
            the quantum :data:`D_S_QUANTUM_M`: written by the same pass, into
            a work array as ``d_s`` (for absurd distances, where the quantum
            is coarsened, a new array from ``ranking_keys``).
        """
        k = self.radii.shape[0]
        n = k * n_phi
        cand = np.empty((3, n))
        d_s = scratch("d_s", n)
        source = np.empty(n, dtype=np.int64)
        keys = scratch("keys", n, np.int64)
        owner = self.owner if owner_ids is None else np.asarray(owner_ids)[self.owner]
        trig = _trig(n_phi)
        o = np.zeros(3) if origin is None else origin
        top, ok = _candidate_pass(self.centres, self.d1, self.d2, trig[0], trig[1], goal,
                                  owner.astype(np.int64), o, float(reach), D_S_QUANTUM_M, cand,
                                  d_s, source, keys, bool(path_rank))  # fmt: skip
        if not (ok and top * (n + 1) / MAX_KEY <= D_S_QUANTUM_M):
            # Absurd distances: ranking_keys may coarsen the quantum (or fall back).
            keys = ranking_keys(d_s, D_S_QUANTUM_M)
        return cand, d_s, source, keys


@njit(cache=True, error_model="numpy")
def _candidate_pass(centres, d1, d2, cos, sin, goal, owner, origin, reach, quantum, cand, d_s,
                    source, keys, path_rank=False):  # fmt: skip
    """``cand[:, k n + p] = centres[:, k] + cos[p] d1[:, k] + sin[p] d2[:, k]``
    (eq. 10; ``d1``, ``d2`` scaled to r_s), ``d_s`` its distance to ``goal``
    (eq. 11), ``keys`` its ranking key (:func:`rank_key` with ``quantum``) and
    ``source`` the circle's ``owner``, every candidate written once; with
    ``reach`` > 0 the candidate is then moved out to ``reach`` from ``origin``
    (:func:`pushed_out`); with ``path_rank``, ``d_s`` and ``keys`` are those of
    the flight length through the moved point, ``|c - origin| + |goal - c|``,
    and the bound per circle is ``2 max(reach, |centre - origin| + r_s) +
    |goal - origin|``. The sums are in that order on every machine (a
    matrix product's order and fused multiply-adds depend on the BLAS
    kernel). Returns (an upper bound on the largest d_s, every key valid):
    per circle ``|centre - goal| + r_s`` (inflated by 1e-12 for rounding), so
    that the inner loop has no float max reduction and vectorises."""
    n_phi = cos.size
    n = keys.size
    gx, gy, gz = goal[0], goal[1], goal[2]
    push = reach > 0.0
    hx, hy, hz = gx - origin[0], gy - origin[1], gz - origin[2]
    to_goal = math.sqrt(hx * hx + hy * hy + hz * hz)  # |goal - origin|, path_rank's bound
    top = 0.0
    ok = True
    for k in range(centres.shape[1]):
        cx, cy, cz = centres[0, k], centres[1, k], centres[2, k]
        ax, ay, az = d1[0, k], d1[1, k], d1[2, k]
        bx, by, bz = d2[0, k], d2[1, k], d2[2, k]
        own = owner[k]
        o = k * n_phi
        r_k = math.sqrt(ax * ax + ay * ay + az * az)
        if path_rank:
            wx, wy, wz = cx - origin[0], cy - origin[1], cz - origin[2]
            out_k = max(reach, math.sqrt(wx * wx + wy * wy + wz * wz) + r_k)
            reach_k = 2.0 * out_k + to_goal
        else:
            ux, uy, uz = cx - gx, cy - gy, cz - gz
            reach_k = math.sqrt(ux * ux + uy * uy + uz * uz) + r_k
        top = max(top, reach_k * (1.0 + 1e-12))
        for p in range(n_phi):
            c, s = cos[p], sin[p]
            x = cx + (c * ax + s * bx)
            y = cy + (c * ay + s * by)
            z = cz + (c * az + s * bz)
            xo, yo, zo = x, y, z  # before the push: eq. (11) ranks these
            if push:
                x, y, z = pushed_out(x, y, z, origin, reach)
            if path_rank:
                fx, fy, fz = x - origin[0], y - origin[1], z - origin[2]
                ex, ey, ez = x - gx, y - gy, z - gz
                ds = math.sqrt(fx * fx + fy * fy + fz * fz) + math.sqrt(ex * ex + ey * ey + ez * ez)
            else:
                ex, ey, ez = xo - gx, yo - gy, zo - gz
                ds = math.sqrt(ex * ex + ey * ey + ez * ez)  # eq. (11)
            d_s[o + p] = ds
            key, valid = rank_key(ds, quantum, n, o + p)
            keys[o + p] = key
            ok &= valid
            cand[0, o + p], cand[1, o + p], cand[2, o + p] = x, y, z
            source[o + p] = own
    return top, ok


@njit(cache=True, inline="always")
def pushed_out(x: float, y: float, z: float, r0: np.ndarray, reach: float):
    """Point ``(x, y, z)`` (NED, m) moved out to ``reach`` (m) from ``r0`` along its
    own direction if it is nearer (tube-safe's look-ahead); else, or at ``r0``
    itself, unchanged in value."""
    d0, d1, d2 = x - r0[0], y - r0[1], z - r0[2]
    lp = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if lp >= reach or lp <= 1e-9:
        # Scale 1 (reach / lp <= 1): no division, the same value as d * 1.0.
        return r0[0] + d0, r0[1] + d1, r0[2] + d2
    scale = max(1.0, reach / lp)
    return r0[0] + d0 * scale, r0[1] + d1 * scale, r0[2] + d2 * scale


@lru_cache(maxsize=8)
def _trig(n_phi: int) -> np.ndarray:
    """Rows cos(phi), sin(phi), 1 over the phi grid, (3, n_phi), read-only."""
    phi = phi_grid(n_phi)
    out = np.stack([np.cos(phi), np.sin(phi), np.ones(n_phi)])
    out.setflags(write=False)
    return out


def _circles(r, P, V, A, R, t1, params: TubeParams, tube_step: float | None = None) -> _Circles:
    """Nominal and tube circles of m obstacles (P, V, A (m, 3); R, t1 (m,)).

    Ordered obstacle by obstacle: its nominal circle (eqs. 5-10), then its
    tube circles by increasing time (Sec. III-B), every ``tube_step`` s
    (default: t_p of ``params``). One compiled pass (:func:`_circle_pass`).
    """
    step = params.tube_step if tube_step is None else tube_step
    k_max = int(np.floor(params.tube_half_length / step + 1e-9))
    out = _circle_pass(
        np.ascontiguousarray(r, dtype=np.float64), np.ascontiguousarray(P, dtype=np.float64),
        np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(A, dtype=np.float64),
        np.ascontiguousarray(R, dtype=np.float64), np.ascontiguousarray(t1, dtype=np.float64),
        k_max, float(step), float(params.min_obstacle_speed),
    )  # fmt: skip
    return _Circles(*out)


@njit(cache=True, inline="always")
def _unit_or(x: float, y: float, z: float, fx: float, fy: float, fz: float):
    """Unit vector of ``(x, y, z)``, or ``(fx, fy, fz)`` if its norm is <= 1e-9."""
    norm = math.sqrt(x * x + y * y + z * z)
    if norm > 1e-9:
        return x / norm, y / norm, z / norm
    return fx, fy, fz


@njit(cache=True)
def _circle_pass(r, P, V, A, R, t1, k_max, t_p, min_speed):
    """The circles of :func:`_circles`: (centres, normals, radii, times, owner,
    slow, d1, d2), geometry component-major (3, K), d1 and d2 scaled to r_s.

    Per obstacle, column 0 is the nominal circle at t1 (eqs. 5-9), columns
    1..2 k_max + 1 the tube at ``t1 + k t_p``, k = -k_max..k_max, kept where
    that time is >= 0 (-1e-9), clamped to 0; all but the nominal one are
    dropped when the tube is slow throughout. The centre is eq. (2), the
    normal the unit predicted velocity (eq. 7), or below ``min_speed`` the
    unit line of sight from the centre to the UAV (up, -z, if there is none)
    with the circle moved to the tangent plane facing the UAV (eta = 0). The
    arithmetic is that of the numpy form it replaces, operation for operation."""
    m = t1.shape[0]
    L = 2 * k_max + 2
    cen = np.empty((3, m * L))
    nor = np.empty((3, m * L))
    tim = np.empty(m * L)
    slo = np.empty(m * L, dtype=np.bool_)
    keep = np.empty(m * L, dtype=np.bool_)
    for j in range(m):
        px, py, pz = P[j, 0], P[j, 1], P[j, 2]
        vx, vy, vz = V[j, 0], V[j, 1], V[j, 2]
        ax, ay, az = A[j, 0], A[j, 1], A[j, 2]
        static = True
        for c in range(L):
            t = t1[j] if c == 0 else t1[j] + (c - 1 - k_max) * t_p
            ok = t >= -1e-9
            t = max(t, 0.0)
            h = 0.5 * t * t
            x = px + t * vx + h * ax  # eq. (2)
            y = py + t * vy + h * ay
            z = pz + t * vz + h * az
            ux, uy, uz = vx + t * ax, vy + t * ay, vz + t * az  # eq. (7)
            speed = math.sqrt(ux * ux + uy * uy + uz * uz)
            slow = speed < min_speed
            lx, ly, lz = r[0] - x, r[1] - y, r[2] - z  # line of sight to the UAV
            if slow:
                nx, ny, nz = _unit_or(lx, ly, lz, 0.0, 0.0, -1.0)  # up if there is none
            else:
                nx, ny, nz = ux / speed, uy / speed, uz / speed
            if c == 0:
                # Nominal circle: eqs. (5)-(9). A coincides with B': take eta = 0.
                rax, ray, raz = _unit_or(lx, ly, lz, nx, ny, nz)  # eq. (5)
                ce = min(max(rax * nx + ray * ny + raz * nz, -1.0), 1.0)  # eq. (6)
                off = R[j] * ce
                x, y, z = x + off * nx, y + off * ny, z + off * nz  # eqs. (8)-(9)
            elif slow:
                # Momentarily static sphere in the tube: tangent-plane circle facing the UAV.
                x, y, z = x + R[j] * nx, y + R[j] * ny, z + R[j] * nz
            if c > 0 and not (slow or not ok):
                static = False
            q = j * L + c
            cen[0, q], cen[1, q], cen[2, q] = x, y, z
            nor[0, q], nor[1, q], nor[2, q] = nx, ny, nz
            tim[q], slo[q], keep[q] = t, slow, ok or c == 0
        if static:
            # A tube that is slow throughout would only repeat the nominal circle.
            for c in range(1, L):
                keep[j * L + c] = False
    k = 0
    for q in range(m * L):
        k += keep[q]
    centres, normals = np.empty((3, k)), np.empty((3, k))
    d1, d2 = np.empty((3, k)), np.empty((3, k))
    radii, times = np.empty(k), np.empty(k)
    owner = np.empty(k, dtype=np.int64)
    slow_out = np.empty(k, dtype=np.bool_)
    o = 0
    for q in range(m * L):
        if not keep[q]:
            continue
        j = q // L
        x, y, z = nor[0, q], nor[1, q], nor[2, q]
        for c in range(3):
            centres[c, o], normals[c, o] = cen[c, q], nor[c, q]
        radii[o], times[o], owner[o], slow_out[o] = R[j], tim[q], j, slo[q]
        # The fixed basis of the circle's plane, scaled to r_s (eq. 10).
        e0, e1, e2, f0, f1, f2 = basis_of(x, y, z)
        rr = R[j]
        d1[0, o], d1[1, o], d1[2, o] = e0 * rr, e1 * rr, e2 * rr
        d2[0, o], d2[1, o], d2[2, o] = f0 * rr, f1 * rr, f2 * rr
        o += 1
    return centres, normals, radii, times, owner, slow_out, d1, d2


def _circle_set(r, p, v, a, radius, t1, params, nominal_only: bool) -> CircleSet:
    circles = _circles(
        r, p[None, :], v[None, :], a[None, :], np.array([float(radius)]),
        np.array([float(t1)]), params,
    )
    k = 1 if nominal_only else circles.radii.shape[0]
    pts = circles.points(params.n_phi)[:, :k]
    return CircleSet(
        points=np.moveaxis(pts, 0, -1),
        centres=circles.centres[:, :k].T,
        normals=circles.normals[:, :k].T,
        radii=circles.radii[:k],
        times=circles.times[:k],
        source=circles.owner[:k],
        degenerate=circles.slow[:k],
    )


def nominal_circle(
    r: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    radius: float,
    t1: float,
    params: TubeParams | None = None,
) -> CircleSet:
    """Nominal candidates of eqs. (5)-(10) for one obstacle.

    Parameters
    ----------
    r : ndarray, shape (3,)
        UAV position now, NED, m (point A).
    p, v, a : ndarray, shape (3,)
        Obstacle position (m), velocity (m/s), acceleration (m/s^2) now, NED.
    radius : float
        r_s, m.
    t1 : float
        First collision time of eq. (4), s after t0.
    params : TubeParams, optional
        ``n_phi`` and ``min_obstacle_speed`` (below which the line of sight
        replaces the velocity as the normal, and eta = 0).

    Returns
    -------
    CircleSet
        One circle (K = 1): centre C of eq. (9), radius r_s, normal
        ``unit(v_e(t1))`` of eq. (7).
    """
    prm = _default_tube() if params is None else params
    return _circle_set(
        as_vector3(r, "r"), as_vector3(p, "p"), as_vector3(v, "v"), as_vector3(a, "a"),
        radius, t1, prm, nominal_only=True,
    )


def tube_candidates(
    r: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    radius: float,
    t1: float,
    params: TubeParams | None = None,
) -> CircleSet:
    """Nominal circle plus the bounding-tube circles of one obstacle (Sec. III-B).

    Tube circles are at ``t1 + k t_p`` for integer k with
    ``|k t_p| <= Dt_b`` and ``t1 + k t_p >= 0``; each is the great circle of
    the predicted sphere (centre eq. 2, radius r_s) normal to the predicted
    velocity (eq. 7); see the module docstring for this reading and for the
    slow-obstacle rule.

    Parameters
    ----------
    r : ndarray, shape (3,)
        UAV position now, NED, m.
    p, v, a : ndarray, shape (3,)
        Obstacle position (m), velocity (m/s), acceleration (m/s^2) now, NED.
    radius : float
        r_s, m.
    t1 : float
        First collision time of eq. (4), s after t0.
    params : TubeParams, optional
        t_p, Dt_b, n_phi, min_obstacle_speed.

    Returns
    -------
    CircleSet
        The nominal circle first (row 0), then the tube circles in time order.
    """
    prm = _default_tube() if params is None else params
    return _circle_set(
        as_vector3(r, "r"), as_vector3(p, "p"), as_vector3(v, "v"), as_vector3(a, "a"),
        radius, t1, prm, nominal_only=False,
    )


def tube_aiming_point(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: TubeParams | None = None,
) -> GuidanceDecision:
    """Aiming point of the bounding-tube method against several obstacles.

    Parameters
    ----------
    uav_position, uav_velocity : array_like, shape (3,)
        UAV position (m) and velocity (m/s) now, NED.
    goal : array_like, shape (3,)
        Goal point, NED, m.
    obstacles : sequence of ObstacleEstimate
        Obstacle estimates now (NED, SI; radius r_s with the margin). May be
        empty.
    params : TubeParams, optional
        Design parameters; the paper's eq. (16) values by default.

    Returns
    -------
    GuidanceDecision
        ``avoid`` False and ``aiming_point`` None when no obstacle is on a
        collision course (fly to the goal). Otherwise the aiming point, the
        threatening obstacles and their t1, all pooled candidates with their
        source obstacle, the number pruned before the chosen one, the chosen
        row, and ``fallback`` ("escape", "max_clearance", "hold", "los_normal") when
        one was used.

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes or non-positive radii, naming the
        offending argument.
    """
    prm = _default_tube() if params is None else params
    screened = screen_threats(
        uav_position, uav_velocity, goal, obstacles, prm.detect_step, prm.detect_horizon
    )
    if screened is None:
        return GuidanceDecision(avoid=False, aiming_point=None)
    r, v, g, P, V, A, R, t1_all, threat = screened

    circles = _circles(r, P[threat], V[threat], A[threat], R[threat], t1_all[threat], prm)
    cand, d_s, source, keys = circles.candidates(prm.n_phi, g, threat)  # eqs. (10), (11)
    common = dict(
        avoid=True,
        threat_indices=tuple(int(j) for j in threat),
        t1=tuple(float(t1_all[j]) for j in threat),
        candidates=cand.T,
        candidate_source=source,
    )

    if np.any(t1_all[threat] == 0.0):
        # The UAV is inside some r_s now: every flight fails at its first sample.
        aim = escape_point(r, P, V, R, prm.escape_margin)
        return GuidanceDecision(aiming_point=aim, fallback="escape", **common)

    checker = FlightChecker(r, cand, P, V, A, R, prm.speed_mps, prm.detect_step, source)
    res = first_passing(keys, checker)
    common["candidate_verdict"] = CheckVerdict(checker)  # for logs only
    chosen = int(res.index)
    if not res.passed:
        fallback = "max_clearance"
        t_go = float(np.linalg.norm(cand[:, chosen] - r)) / prm.speed_mps  # eq. (13)
        if _hold_clearance(r, P, V, A, R, t_go, prm.detect_step) > res.clearance:
            return GuidanceDecision(
                aiming_point=r.copy(), n_pruned=res.n_rejected, fallback="hold", **common
            )
    elif circles.slow[chosen // prm.n_phi]:
        fallback = "los_normal"
    else:
        fallback = None
    return GuidanceDecision(
        aiming_point=cand[:, chosen].copy(),
        n_pruned=res.n_rejected,
        source_index=int(source[chosen]),
        fallback=fallback,
        chosen_index=chosen,
        **common,
    )


def _hold_clearance(
    r: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    horizon: float,
    step: float,
) -> float:
    """Least predicted clearance (distance - r_s, m) of a UAV held at ``r`` (NED, m)
    from every obstacle's eq. (2) path, sampled every ``step`` s over [0, horizon]."""
    t = np.append(np.arange(0.0, horizon, step), horizon)[:, None]
    centres = predict_obstacle_position(P[None], V[None], A[None], t)  # eq. (2), (T, n, 3)
    dist = np.linalg.norm(centres - r, axis=2) - R[None]
    return float(dist.min())
