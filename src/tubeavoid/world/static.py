"""Static world: the ground and vertical primitives (poles, trees, boxes).

All geometry is in the NED world frame (x north, y east, z DOWN), metres.
"Up" is towards -z: the ground lies at a positive z below a vehicle at
z = 0, and a pole standing on the ground extends from its base towards
negative z.

Primitives
----------
* :class:`GroundPlane` -- an infinite plane, flat at ``ground_z_m`` or with a
  gentle slope; the solid is the half-space below it.
* :class:`Cylinder` -- a vertical solid cylinder with flat caps (a pole or a
  tree trunk) standing on its ``base`` point.
* :class:`Box` -- a solid box (a building, a wall) turned by ``yaw_deg`` about
  the down axis.

Each offers exact ray intersection (:meth:`intersect`: nearest entry distance
and outward surface normal, vectorised over rays) and the exact signed
distance from points to its surface (:meth:`signed_distance`: negative inside
the solid, vectorised over points). Rays starting inside or on the solid
report no hit, as the LiDAR ignores a sphere that contains the sensor.

LiDAR hit codes
---------------
:func:`tubeavoid.world.lidar.lidar_scan` labels each point in
``Scan.hit_index``: spheres ``0 .. M-1`` (index into ``centers``),
:data:`CLUTTER_HIT` = -1 for clutter added by the loop, :data:`GROUND_HIT` = -2
for any :class:`GroundPlane` in ``statics``, and ``-(3 + j)`` for the other
static ``statics[j]`` (:func:`static_hit_code`, :func:`static_index`).

Ground truth: :func:`static_separation` (vehicle centre to the nearest static
surface, m; collision below the body radius, as for spheres) and
:func:`static_distances` (every point to every static). Scenario tables:
:func:`ground_from_world` (``[world] ground_z_m``, ``ground_slope_deg``,
``ground_slope_azimuth_deg``) and :func:`static_from_table` (``[[static]]``
with ``type = "cylinder"``: ``base``, ``radius``, ``height``; ``type =
"box"``: ``center``, ``size``, ``yaw_deg``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "CLUTTER_HIT",
    "GROUND_HIT",
    "GROUND_KEYS",
    "STATIC_KEYS",
    "Box",
    "Cylinder",
    "GroundPlane",
    "StaticPrimitive",
    "any_moving",
    "ground_from_world",
    "static_distances",
    "static_from_table",
    "static_hit_code",
    "static_index",
    "static_separation",
    "statics_at",
]

CLUTTER_HIT = -1
"""``Scan.hit_index`` of a clutter point (added by the simulation loop)."""
GROUND_HIT = -2
"""``Scan.hit_index`` of a point on a :class:`GroundPlane`."""


def _finite(value: object, name: str, cls: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{cls}.{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{cls}.{name} must be finite, got {value!r}")
    return v


def _triple(value: object, name: str, cls: str) -> tuple[float, float, float]:
    try:
        items = list(value)  # type: ignore[call-overload]
    except TypeError:
        raise ValueError(f"{cls}.{name} must be a 3-vector, got {value!r}") from None
    if len(items) != 3:
        raise ValueError(f"{cls}.{name} must be a 3-vector, got {value!r}")
    return tuple(_finite(v, name, cls) for v in items)  # type: ignore[return-value]


def _points(points: object) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {np.shape(points)}")
    return p


def _rays(origin: object, directions: object) -> tuple[np.ndarray, np.ndarray]:
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError("origin must be a finite 3-vector")
    d = _points(directions)
    n = np.sqrt(np.einsum("ij,ij->i", d, d))
    if not np.all(n > 0.0) or not np.all(np.isfinite(d)):
        raise ValueError("directions must be finite and non-zero")
    return o, d / n[:, None]


@dataclass(frozen=True)
class GroundPlane:
    """The ground: a plane, flat or gently sloped; the solid below it (NED, m).

    Parameters
    ----------
    ground_z_m : float
        Ground height (NED z, positive down) at the horizontal origin
        x = y = 0, m. A vehicle at z = 0 flies ``ground_z_m`` above it.
    slope_deg : float
        Angle between the plane and the horizontal, degrees, in [0, 30].
    slope_azimuth_deg : float
        Direction in which the ground RISES, degrees from north (+x) towards
        east (+y). The ground height is
        ``z(x, y) = ground_z_m - tan(slope) (x cos(az) + y sin(az))``.
    """

    ground_z_m: float
    slope_deg: float = 0.0
    slope_azimuth_deg: float = 0.0

    def __post_init__(self) -> None:
        cls = type(self).__name__
        object.__setattr__(self, "ground_z_m", _finite(self.ground_z_m, "ground_z_m", cls))
        s = _finite(self.slope_deg, "slope_deg", cls)
        if not 0.0 <= s <= 30.0:
            raise ValueError(f"{cls}.slope_deg must be in [0, 30], got {self.slope_deg!r}")
        object.__setattr__(self, "slope_deg", s)
        a = _finite(self.slope_azimuth_deg, "slope_azimuth_deg", cls)
        if not -360.0 <= a <= 360.0:
            raise ValueError(
                f"{cls}.slope_azimuth_deg must be in [-360, 360], got {self.slope_azimuth_deg!r}"
            )
        object.__setattr__(self, "slope_azimuth_deg", a)

    @property
    def normal(self) -> np.ndarray:
        """Unit normal pointing up, out of the ground into the air (NED: n_z < 0)."""
        s, a = math.radians(self.slope_deg), math.radians(self.slope_azimuth_deg)
        return np.array([-math.sin(s) * math.cos(a), -math.sin(s) * math.sin(a), -math.cos(s)])

    @property
    def offset_m(self) -> float:
        """``d`` in ``height = normal . p + d``: the signed height of p above the plane, m."""
        return float(-self.normal[2] * self.ground_z_m)

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """Ground z (NED, m) below the horizontal position(s) ``(x, y)``, m."""
        s, a = math.radians(self.slope_deg), math.radians(self.slope_azimuth_deg)
        along = np.multiply(x, math.cos(a)) + np.multiply(y, math.sin(a))
        return self.ground_z_m - math.tan(s) * along

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from points to the plane, m: positive above, negative below.

        Parameters
        ----------
        points : array_like, shape (N, 3) or (3,)
            NED, m.

        Returns
        -------
        ndarray, shape (N,)
        """
        return _points(points) @ self.normal + self.offset_m

    def _distance_scalar(self, x: float, y: float, z: float) -> float:
        n = self.normal
        return float(n[0] * x + n[1] * y + n[2] * z + self.offset_m)

    def _entry(self, o: np.ndarray, dx, dy, dz) -> tuple[np.ndarray, np.ndarray]:
        """Entry distance (inf: no hit) and cos(incidence) of rays from ``o``."""
        nx, ny, nz = self.normal
        h = nx * o[0] + ny * o[1] + nz * o[2] + self.offset_m
        cos_i = -(nx * dx + ny * dy + nz * dz)
        if not h > 0.0:
            return np.full(np.shape(cos_i), np.inf), cos_i
        with np.errstate(divide="ignore"):
            t = np.where(cos_i > 0.0, h / np.where(cos_i > 0.0, cos_i, 1.0), np.inf)
        return t, cos_i

    def intersect(
        self, origin: np.ndarray, directions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hit of rays with the plane.

        Parameters
        ----------
        origin : array_like, shape (3,)
            Ray origin, NED, m; above the plane, else no ray hits.
        directions : array_like, shape (K, 3)
            Ray directions, NED (normalised here).

        Returns
        -------
        t : ndarray, shape (K,)
            Distance along the unit ray to the hit, m; inf where none.
        normal : ndarray, shape (K, 3)
            Outward (up) unit normal at the hit; NaN where none.
        """
        o, d = _rays(origin, directions)
        t, _ = self._entry(o, d[:, 0], d[:, 1], d[:, 2])
        normal = np.where(np.isfinite(t)[:, None], self.normal[None, :], np.nan)
        return t, normal


@dataclass(frozen=True)
class Cylinder:
    """A vertical solid cylinder with flat caps: a pole or a tree (NED, m).

    Parameters
    ----------
    base : array_like, shape (3,)
        Centre of the bottom cap, NED, m (on the ground for a standing pole).
    radius : float
        Radius, m (> 0).
    height : float
        Height, m (> 0): the cylinder spans z in ``[base_z - height, base_z]``
        (it extends up, towards negative z, from its base).
    """

    base: tuple[float, float, float]
    radius: float
    height: float

    def __post_init__(self) -> None:
        cls = type(self).__name__
        object.__setattr__(self, "base", _triple(self.base, "base", cls))
        for name in ("radius", "height"):
            v = _finite(getattr(self, name), name, cls)
            if not v > 0.0:
                raise ValueError(f"{cls}.{name} must be > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)

    @property
    def z_range(self) -> tuple[float, float]:
        """``(z_top, z_bottom)``, NED, m (z_top < z_bottom)."""
        return self.base[2] - self.height, self.base[2]

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Exact distance from points to the cylinder's surface, m (negative inside).

        Parameters
        ----------
        points : array_like, shape (N, 3) or (3,)
            NED, m.

        Returns
        -------
        ndarray, shape (N,)
        """
        p = _points(points)
        bx, by, bz = self.base
        q_r = np.hypot(p[:, 0] - bx, p[:, 1] - by) - self.radius
        q_z = np.abs(p[:, 2] - (bz - 0.5 * self.height)) - 0.5 * self.height
        return np.minimum(np.maximum(q_r, q_z), 0.0) + np.hypot(
            np.maximum(q_r, 0.0), np.maximum(q_z, 0.0)
        )

    def _distance_scalar(self, x: float, y: float, z: float) -> float:
        bx, by, bz = self.base
        q_r = math.hypot(x - bx, y - by) - self.radius
        q_z = abs(z - (bz - 0.5 * self.height)) - 0.5 * self.height
        return min(max(q_r, q_z), 0.0) + math.hypot(max(q_r, 0.0), max(q_z, 0.0))

    def _entry(self, o: np.ndarray, dx, dy, dz, want_side: bool = False):
        """Entry distance (inf: no hit) and cos(incidence) of rays from ``o``
        (outside the solid); with ``want_side`` also whether the side was hit."""
        bx, by, bz = self.base
        px, py = o[0] - bx, o[1] - by
        r = self.radius
        a = dx * dx + dy * dy
        b = dx * px + dy * py
        c = px * px + py * py - r * r
        disc = b * b - a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(np.maximum(disc, 0.0))
            # Roots of a t^2 + 2 b t + c = 0 without cancellation.
            q = -(b + np.copysign(sq, b))
            r1, r2 = q / a, c / q
            s_lo, s_hi = np.minimum(r1, r2), np.maximum(r1, r2)
            vertical = a == 0.0
            if np.any(vertical):
                inside = c <= 0.0
                s_lo = np.where(vertical, np.where(inside, -np.inf, np.inf), s_lo)
                s_hi = np.where(vertical, np.where(inside, np.inf, -np.inf), s_hi)
            s_lo = np.where(disc < 0.0, np.inf, s_lo)
            z_top, z_bot = self.z_range
            z1, z2 = (z_top - o[2]) / dz, (z_bot - o[2]) / dz
            z_lo, z_hi = np.minimum(z1, z2), np.maximum(z1, z2)
            if np.any(dz == 0.0):
                inside_z = (z_top < o[2]) & (o[2] < z_bot)
                flat = dz == 0.0
                z_lo = np.where(flat, -np.inf if inside_z else np.inf, z_lo)
                z_hi = np.where(flat, np.inf if inside_z else -np.inf, z_hi)
        t_in = np.maximum(s_lo, z_lo)
        t_out = np.minimum(s_hi, z_hi)
        hit = (t_in <= t_out) & (t_in > 0.0)
        t = np.where(hit, t_in, np.inf)
        side = s_lo >= z_lo
        # Side: cos(incidence) = -(d . radial) = sqrt(disc) / r at the near root.
        cos_i = np.where(side, sq / r, np.abs(dz))
        if want_side:
            return t, cos_i, side
        return t, cos_i

    def intersect(
        self, origin: np.ndarray, directions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest entry of rays into the cylinder (side or caps).

        Parameters
        ----------
        origin : array_like, shape (3,)
            Ray origin, NED, m; outside the solid, else no ray hits.
        directions : array_like, shape (K, 3)
            Ray directions, NED (normalised here).

        Returns
        -------
        t : ndarray, shape (K,)
            Distance along the unit ray to the entry point, m; inf where none.
        normal : ndarray, shape (K, 3)
            Outward unit normal at the entry point; NaN where none.
        """
        o, d = _rays(origin, directions)
        if self._distance_scalar(*o) <= 0.0:
            return np.full(d.shape[0], np.inf), np.full(d.shape, np.nan)
        t, _, side = self._entry(o, d[:, 0], d[:, 1], d[:, 2], want_side=True)
        finite = np.isfinite(t)
        tt = np.where(finite, t, 0.0)
        p = o + tt[:, None] * d
        normal = np.zeros_like(d)
        radial = p[:, :2] - np.array(self.base[:2])
        normal[:, :2] = radial / self.radius
        cap = np.zeros_like(d)
        cap[:, 2] = -np.sign(d[:, 2])
        normal = np.where(side[:, None], normal, cap)
        normal[~finite] = np.nan
        return t, normal


@dataclass(frozen=True)
class Box:
    """A solid box turned about the down axis: a building or a wall (NED, m).

    Parameters
    ----------
    center : array_like, shape (3,)
        Box centre, NED, m.
    size : array_like, shape (3,)
        Edge lengths along the box's own x, y, z axes before the yaw, m (> 0).
    yaw_deg : float
        Rotation about +z (down), degrees: the box's x axis points
        ``(cos yaw, sin yaw, 0)`` (from north towards east).
    velocity : array_like, shape (3,)
        Constant velocity, NED, m/s (default at rest): a lorry or a bus on
        the road. ``center`` is then the centre at t = 0, and :meth:`at`
        gives the box at a later time.
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw_deg: float = 0.0
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        cls = type(self).__name__
        object.__setattr__(self, "center", _triple(self.center, "center", cls))
        size = _triple(self.size, "size", cls)
        if not all(s > 0.0 for s in size):
            raise ValueError(f"{cls}.size must be > 0 along every axis, got {self.size!r}")
        object.__setattr__(self, "size", size)
        yaw = _finite(self.yaw_deg, "yaw_deg", cls)
        if not -360.0 <= yaw <= 360.0:
            raise ValueError(f"{cls}.yaw_deg must be in [-360, 360], got {self.yaw_deg!r}")
        object.__setattr__(self, "yaw_deg", yaw)
        object.__setattr__(self, "velocity", _triple(self.velocity, "velocity", cls))

    @property
    def moves(self) -> bool:
        """The box has a non-zero velocity (NED, m/s)."""
        return any(v != 0.0 for v in self.velocity)

    def at(self, time_s: float) -> Box:
        """The box at a time.

        Parameters
        ----------
        time_s : float
            Time, s.

        Returns
        -------
        Box
            Centre moved by ``velocity * time_s`` (NED, m), same size and yaw;
            the box itself when it is at rest.
        """
        if not self.moves:
            return self
        c = tuple(c + v * time_s for c, v in zip(self.center, self.velocity, strict=True))
        return Box(c, self.size, self.yaw_deg, self.velocity)

    @property
    def z_range(self) -> tuple[float, float]:
        """``(z_top, z_bottom)``, NED, m (z_top < z_bottom)."""
        return self.center[2] - 0.5 * self.size[2], self.center[2] + 0.5 * self.size[2]

    @property
    def rotation(self) -> np.ndarray:
        """Box axes in the world: columns are the box's x, y, z axes (NED)."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def corners_xy(self) -> np.ndarray:
        """The four corners of the footprint, shape (4, 2), NED x, y, m."""
        hx, hy = 0.5 * self.size[0], 0.5 * self.size[1]
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return local @ self.rotation[:2, :2].T + np.array(self.center[:2])

    def _local(self, p: np.ndarray) -> np.ndarray:
        return (p - np.array(self.center)) @ self.rotation

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Exact distance from points to the box's surface, m (negative inside).

        Parameters
        ----------
        points : array_like, shape (N, 3) or (3,)
            NED, m.

        Returns
        -------
        ndarray, shape (N,)
        """
        q = np.abs(self._local(_points(points))) - 0.5 * np.array(self.size)
        outside = np.sqrt(np.einsum("ij,ij->i", np.maximum(q, 0.0), np.maximum(q, 0.0)))
        return outside + np.minimum(q.max(axis=1), 0.0)

    def _distance_scalar(self, x: float, y: float, z: float) -> float:
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        rx, ry, rz = x - self.center[0], y - self.center[1], z - self.center[2]
        q = (
            abs(c * rx + s * ry) - 0.5 * self.size[0],
            abs(-s * rx + c * ry) - 0.5 * self.size[1],
            abs(rz) - 0.5 * self.size[2],
        )
        out = math.sqrt(sum(max(v, 0.0) ** 2 for v in q))
        return out + min(max(q), 0.0)

    def _entry(self, o: np.ndarray, dx, dy, dz, want_face: bool = False):
        """Entry distance (inf: no hit) and cos(incidence) of rays from ``o``
        (outside the solid); with ``want_face`` also the entry axis (0, 1, 2)."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        rx, ry, rz = o[0] - self.center[0], o[1] - self.center[1], o[2] - self.center[2]
        lo_ = (c * rx + s * ry, -s * rx + c * ry, rz)
        ld = (c * dx + s * dy, -s * dx + c * dy, dz)
        lows, highs = [], []
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(3):
                h = 0.5 * self.size[k]
                t1, t2 = (-h - lo_[k]) / ld[k], (h - lo_[k]) / ld[k]
                low, high = np.minimum(t1, t2), np.maximum(t1, t2)
                par = ld[k] == 0.0
                if np.any(par):
                    inside = -h < lo_[k] < h
                    low = np.where(par, -np.inf if inside else np.inf, low)
                    high = np.where(par, np.inf if inside else -np.inf, high)
                lows.append(low)
                highs.append(high)
        t_in = np.maximum(np.maximum(lows[0], lows[1]), lows[2])
        t_out = np.minimum(np.minimum(highs[0], highs[1]), highs[2])
        hit = (t_in <= t_out) & (t_in > 0.0)
        t = np.where(hit, t_in, np.inf)
        fx = (lows[0] >= lows[1]) & (lows[0] >= lows[2])
        fy = ~fx & (lows[1] >= lows[2])
        cos_i = np.where(fx, np.abs(ld[0]), np.where(fy, np.abs(ld[1]), np.abs(ld[2])))
        if want_face:
            return t, cos_i, np.where(fx, 0, np.where(fy, 1, 2))
        return t, cos_i

    def intersect(
        self, origin: np.ndarray, directions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest entry of rays into the box.

        Parameters
        ----------
        origin : array_like, shape (3,)
            Ray origin, NED, m; outside the solid, else no ray hits.
        directions : array_like, shape (K, 3)
            Ray directions, NED (normalised here).

        Returns
        -------
        t : ndarray, shape (K,)
            Distance along the unit ray to the entry point, m; inf where none.
        normal : ndarray, shape (K, 3)
            Outward unit normal at the entry point (a face normal); NaN where none.
        """
        o, d = _rays(origin, directions)
        if self._distance_scalar(*o) <= 0.0:
            return np.full(d.shape[0], np.inf), np.full(d.shape, np.nan)
        t, _, face = self._entry(o, d[:, 0], d[:, 1], d[:, 2], want_face=True)
        rot = self.rotation
        ld = d @ rot
        sign = -np.sign(ld[np.arange(d.shape[0]), face])
        normal = rot[:, face].T * sign[:, None]
        normal[~np.isfinite(t)] = np.nan
        return t, normal


StaticPrimitive = GroundPlane | Cylinder | Box
"""Any static primitive accepted by ``lidar_scan(..., statics=...)``."""


def static_hit_code(j: int, static: StaticPrimitive) -> int:
    """``Scan.hit_index`` of a point on ``statics[j]``: -2 for the ground, else ``-(3 + j)``."""
    return GROUND_HIT if isinstance(static, GroundPlane) else -(3 + int(j))


def static_index(code: int | np.ndarray) -> int | np.ndarray:
    """Index j into ``statics`` of a non-ground static hit code ``-(3 + j)``."""
    return -np.asarray(code) - 3 if isinstance(code, np.ndarray) else -int(code) - 3


def static_distances(points: np.ndarray, statics: Sequence[StaticPrimitive]) -> np.ndarray:
    """Signed distance of every point to every static surface, m.

    Parameters
    ----------
    points : array_like, shape (N, 3) or (3,)
        NED, m.
    statics : sequence of GroundPlane, Cylinder or Box

    Returns
    -------
    ndarray, shape (N, S)
        Column j: distance to ``statics[j]``'s surface (negative inside).
    """
    p = _points(points)
    if not statics:
        return np.zeros((p.shape[0], 0))
    return np.column_stack([s.signed_distance(p) for s in statics])


def static_separation(position: np.ndarray, statics: Sequence[StaticPrimitive]) -> float:
    """Ground-truth separation from the vehicle centre to the static world, m.

    Parameters
    ----------
    position : array_like, shape (3,)
        Vehicle centre, NED, m.
    statics : sequence of GroundPlane, Cylinder or Box

    Returns
    -------
    float
        Smallest signed distance from ``position`` to any static surface, m
        (negative inside a solid; inf without statics). The vehicle collides
        when it is below the body radius, as with spheres (whose separation is
        centre distance minus radius).
    """
    x, y, z = (float(v) for v in np.asarray(position, dtype=float).reshape(3))
    return min((s._distance_scalar(x, y, z) for s in statics), default=math.inf)


def statics_at(statics: Sequence[StaticPrimitive], time_s: float) -> tuple[StaticPrimitive, ...]:
    """The static world at ``time_s`` (s): every moving box placed by :meth:`Box.at`.

    Parameters
    ----------
    statics : sequence of GroundPlane, Cylinder or Box
        The world at t = 0 (``Scenario.statics``).
    time_s : float
        Time, s.

    Returns
    -------
    tuple
        The same primitives, in order; a box at rest is the same object.
    """
    return tuple(s.at(time_s) if isinstance(s, Box) else s for s in statics)


def any_moving(statics: Sequence[StaticPrimitive] | None) -> bool:
    """Whether some primitive moves.

    Parameters
    ----------
    statics : sequence of GroundPlane, Cylinder or Box, or None
        A static world.

    Returns
    -------
    bool
        True when a box of ``statics`` has a non-zero velocity.
    """
    return bool(statics) and any(isinstance(s, Box) and s.moves for s in statics)


# Scenario tables (issue 17 key names): ``[world]`` ground keys and the keys
# of each ``[[static]]`` table by type.
GROUND_KEYS = ("ground_z_m", "ground_slope_deg", "ground_slope_azimuth_deg")
STATIC_KEYS = {
    "cylinder": ("base", "radius", "height"),
    "box": ("center", "size", "yaw_deg", "velocity"),
}
_STATIC_REQUIRED = {"cylinder": ("base", "radius", "height"), "box": ("center", "size")}
_STATIC_CLASS = {"cylinder": Cylinder, "box": Box}


def _field_message(err: ValueError, cls: str, prefix: str) -> str:
    """"Cylinder.radius must be > 0, ..." -> "static[0].radius: must be > 0, ..."."""
    msg = str(err)
    if msg.startswith(cls + "."):
        name, _, rest = msg[len(cls) + 1 :].partition(" ")
        return f"{prefix}{name}: {rest}"
    return f"{prefix.rstrip('.')}: {msg}"


def ground_from_world(world: Mapping[str, Any], prefix: str = "world.") -> GroundPlane | None:
    """The ground of a scenario's ``[world]`` table, or None without ``ground_z_m``.

    Reads only ``ground_z_m`` (NED z of the ground below x = y = 0, m),
    ``ground_slope_deg`` and ``ground_slope_azimuth_deg`` (direction in which
    the ground rises, degrees from north); other keys are the caller's.

    Raises
    ------
    ValueError
        Naming the key (``world.ground_slope_deg: must be in [0, 30] ...``);
        also when a slope key is given without ``ground_z_m``.
    """
    if "ground_z_m" not in world:
        extra = [k for k in GROUND_KEYS[1:] if k in world]
        if extra:
            raise ValueError(f"{prefix}{extra[0]}: needs {prefix}ground_z_m")
        return None
    names = {"ground_z_m": "ground_z_m", "ground_slope_deg": "slope_deg",
             "ground_slope_azimuth_deg": "slope_azimuth_deg"}
    kwargs = {names[k]: world[k] for k in GROUND_KEYS if k in world}
    try:
        return GroundPlane(**kwargs)
    except ValueError as err:
        msg = _field_message(err, "GroundPlane", prefix)
        for k, v in names.items():
            msg = msg.replace(f"{prefix}{v}:", f"{prefix}{k}:")
        raise ValueError(msg) from None


def static_from_table(table: Mapping[str, Any], prefix: str = "static[0].") -> Cylinder | Box:
    """A static primitive from one ``[[static]]`` table of a scenario.

    ``type = "cylinder"`` with ``base`` (NED, m), ``radius`` and ``height``
    (m); ``type = "box"`` with ``center`` (NED, m), ``size`` (m, along x, y, z
    before yaw), optional ``yaw_deg`` and optional ``velocity`` (NED, m/s: a
    moving box, ``center`` at t = 0). Unknown or missing keys are errors.

    Raises
    ------
    ValueError
        Naming the key, e.g. ``static[2].radius: must be > 0, got -1.0``.
    """
    if not isinstance(table, Mapping):
        raise ValueError(f"{prefix.rstrip('.')}: must be a table")
    kind = table.get("type")
    if kind not in STATIC_KEYS:
        raise ValueError(
            f"{prefix}type: must be one of {', '.join(repr(k) for k in STATIC_KEYS)}, got {kind!r}"
        )
    allowed = ("type", *STATIC_KEYS[kind])
    for key in table:
        if key not in allowed:
            raise ValueError(f"{prefix}{key}: unknown key for a {kind} (allowed: "
                             f"{', '.join(allowed)})")
    for key in _STATIC_REQUIRED[kind]:
        if key not in table:
            raise ValueError(f"{prefix}{key}: missing (required for a {kind})")
    cls = _STATIC_CLASS[kind]
    try:
        return cls(**{k: table[k] for k in STATIC_KEYS[kind] if k in table})
    except ValueError as err:
        raise ValueError(_field_message(err, cls.__name__, prefix)) from None
