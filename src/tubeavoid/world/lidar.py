"""Simulated spherical-field LiDAR against spherical obstacles.

Model
-----
* Field of regard: a ball of radius ``params.range_m`` around the sensor (paper
  Sec. II-B1). A return farther than that is not reported.
* Rays on a uniform azimuth/elevation grid, world-aligned and level: the
  vehicle holds its yaw and its roll/pitch stay within 20 degrees, and a level
  grid keeps the geometry independent of attitude; the scanner is treated as
  gimbal-stabilised. Azimuth ``az`` in [0, 360) degrees from north towards
  east; elevation ``el`` in [-90, 90] degrees from the horizontal plane,
  positive up. The ray direction in NED is
  ``(cos el cos az, cos el sin az, -sin el)``. The steps are adjusted so that
  the grid closes (``n_az = round(360 / az_res)``,
  ``n_el = round(180 / el_res) + 1``). The two pole rows hold one ray each
  (azimuth 0): their other azimuths are the same direction.
* Exact ray-sphere intersection with occlusion: each ray reports only its
  nearest hit, so only the side of a sphere facing the sensor is seen and a
  sphere hidden behind another returns nothing.
* Incidence cutoff: a hit whose angle between the ray and the surface normal
  exceeds ``params.max_incidence_deg`` returns nothing (grazing returns are
  weak on real sensors) but still blocks the ray. Without it the spacing of
  returns near a sphere's limb would split one sphere into several
  single-linkage clusters at any practical resolution (see ``LidarParams``).
* Rays crowd towards the poles (azimuth spacing ``az_res * cos el``): a
  sphere straight below returns up to 1 / cos(el) times more points than the
  same sphere on the horizon.
* Sensor inside (or on the surface of) a sphere: that sphere is ignored (no
  points, no occlusion). The vehicle is then already in collision, which the
  simulator detects from the truth; ignoring the sphere keeps the other
  obstacles observable and avoids a 360-degree wall of points.
* Optional Gaussian range noise and independent per-point dropout, drawn from
  an explicit ``numpy.random.Generator``. Noise is added along the ray; the
  range gate ``0 < measured range <= range_m`` is applied to the noisy range
  as well, so no point ever lies outside the field of regard.

Speed: only rays that can hit are cast. For each sphere in range, the rays in
the azimuth/elevation bounding box of its angular disc (limited to the part of
the sphere inside the range ball and within the incidence cutoff; the full
azimuth circle when the disc covers a pole) are intersected with every sphere
in range; duplicates from overlapping windows are removed. The result is exactly the all-rays result
(``windowed=False``), in the same order (ray index, elevation-major).

Static world (``statics=``, :mod:`tubeavoid.world.static`): the ground plane,
vertical cylinders and yawed boxes are intersected exactly together with the
spheres; each ray reports its nearest hit among all of them (a pole hides a
sphere and a sphere a pole), and the incidence cutoff and range gate apply to
every surface. Each surface is cast on its own window, which holds every ray
that can HIT it within range (a grazing hit that does not return still
occludes): for a sphere its angular disc, for a cylinder or a box the azimuth
interval of its footprint times the elevations of its z range, for the ground
the rows that reach it within range, all azimuths (about 45 % of the grid
with the ground 3 m below at the default 20 m range, cast as whole rows; on
flat ground the range is one value per row). Nearest hits are kept on a
per-ray array of the grid. Hit codes in ``Scan.hit_index``: spheres
``0 .. M-1``, clutter -1 (added by the loop), ground -2, ``statics[j]``
otherwise ``-(3 + j)``. With ``statics`` None or empty the spheres-only path
runs, unchanged; with statics, sphere ranges use the same arithmetic, so a
sphere's points are bit-identical whenever no static hides them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numba import njit

from tubeavoid.params import LidarParams
from tubeavoid.types import Scan
from tubeavoid.world.static import Box, Cylinder, GroundPlane, StaticPrimitive, static_hit_code

__all__ = ["lidar_scan", "ray_grid", "ray_directions"]

# Angular padding of the windows, rad: covers rounding in asin/acos so that a
# ray grazing the limb is never left out of its window.
_WINDOW_PAD_RAD = 1e-9


@lru_cache(maxsize=8)
def _grid(az_res_deg: float, el_res_deg: float) -> tuple[np.ndarray, ...]:
    if not (az_res_deg > 0.0 and el_res_deg > 0.0):
        raise ValueError("LiDAR resolutions must be positive")
    n_az = max(int(round(360.0 / az_res_deg)), 1)
    n_el = max(int(round(180.0 / el_res_deg)), 1) + 1
    az = np.arange(n_az) * (2.0 * math.pi / n_az)
    el = np.arange(n_el) * (math.pi / (n_el - 1)) - 0.5 * math.pi
    cos_el, sin_el = np.cos(el), np.sin(el)
    # Exact poles so that the pole rays point straight down / up.
    cos_el[0] = cos_el[-1] = 0.0
    sin_el[0], sin_el[-1] = -1.0, 1.0
    arrays = (az, el, np.cos(az), np.sin(az), cos_el, sin_el)
    for a in arrays:
        a.flags.writeable = False
    return arrays


@lru_cache(maxsize=4)
def _grid_dirs(az_res_deg: float, el_res_deg: float) -> np.ndarray:
    """Unit direction of every (row, column) of the grid, shape (n_el * n_az, 3),
    NED, by ray index; the same products as the casts, so the same bits."""
    _, _, cos_az, sin_az, cos_el, sin_el = _grid(az_res_deg, el_res_deg)
    n_az, n_el = cos_az.size, cos_el.size
    dirs = np.empty((n_el, n_az, 3))
    dirs[:, :, 0] = cos_el[:, None] * cos_az[None, :]
    dirs[:, :, 1] = cos_el[:, None] * sin_az[None, :]
    dirs[:, :, 2] = -sin_el[:, None]
    dirs = dirs.reshape(n_el * n_az, 3)
    dirs.flags.writeable = False
    return dirs


def ray_grid(params: LidarParams) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth and elevation grids of the scanner.

    Parameters
    ----------
    params : LidarParams

    Returns
    -------
    azimuth_rad : ndarray, shape (n_az,)
        Azimuths, rad, from north (+x) towards east (+y), in [0, 2 pi).
    elevation_rad : ndarray, shape (n_el,)
        Elevations, rad, positive up (towards -z), in [-pi/2, pi/2].
    """
    az, el = _grid(float(params.azimuth_resolution_deg), float(params.elevation_resolution_deg))[:2]
    return az, el


def ray_directions(params: LidarParams) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions of every ray cast, NED world frame.

    Parameters
    ----------
    params : LidarParams

    Returns
    -------
    directions : ndarray, shape (K, 3)
        Unit vectors, NED; K = (n_el - 2) n_az + 2.
    ray_id : ndarray, shape (K,), int
        Ray index ``i_el * n_az + i_az``, ascending.
    """
    az, _, cos_az, sin_az, cos_el, sin_el = _grid(
        float(params.azimuth_resolution_deg), float(params.elevation_resolution_deg)
    )
    n_az, n_el = az.size, cos_el.size
    ids = np.arange(n_az * n_el)
    i_el, i_az = np.divmod(ids, n_az)
    keep = ((i_el != 0) & (i_el != n_el - 1)) | (i_az == 0)
    i_el, i_az, ids = i_el[keep], i_az[keep], ids[keep]
    dirs = np.column_stack(
        (cos_el[i_el] * cos_az[i_az], cos_el[i_el] * sin_az[i_az], -sin_el[i_el])
    )
    return dirs, ids


def _window(
    c: np.ndarray,
    dist: float,
    radius: float,
    range_m: float,
    sin_inc_max: float,
    n_az: int,
    n_el: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the rays that can return from one sphere."""
    # A ray at angle theta from the centre direction meets the surface with
    # incidence i where D sin(theta) = r sin(i): returning rays lie within
    # asin(r sin(i_max) / D), inside the angular disc asin(r / D).
    half_inc = math.asin(min(radius * sin_inc_max / dist, 1.0))
    tangent_sq = dist * dist - radius * radius
    if range_m * range_m < tangent_sq:
        # Only the cap nearer than range_m can return: its angular radius from
        # the law of cosines in the sensor-centre-surface triangle.
        cos_beta = (range_m * range_m + tangent_sq) / (2.0 * range_m * dist)
        half = min(half_inc, math.acos(min(cos_beta, 1.0)))
    else:
        half = half_inc
    half += _WINDOW_PAD_RAD
    el_c = math.asin(max(-1.0, min(1.0, -c[2] / dist)))
    step_el = math.pi / (n_el - 1)
    lo = max(math.floor((el_c - half + 0.5 * math.pi) / step_el), 0)
    hi = min(math.ceil((el_c + half + 0.5 * math.pi) / step_el), n_el - 1)
    rows = np.arange(lo, hi + 1)
    cos_el_c = math.cos(el_c)
    if abs(el_c) + half >= 0.5 * math.pi or math.sin(half) >= cos_el_c:
        return rows, np.arange(n_az)
    # Largest azimuth offset of a spherical cap not containing a pole.
    w = math.asin(math.sin(half) / cos_el_c)
    az_c = math.atan2(c[1], c[0])
    step_az = 2.0 * math.pi / n_az
    j_lo = math.floor((az_c - w) / step_az)
    j_hi = math.ceil((az_c + w) / step_az)
    if j_hi - j_lo + 1 >= n_az:
        return rows, np.arange(n_az)
    # Ascending columns even across azimuth 0: the block's rays are then in
    # ray-index order (row-major), with no sort needed after the cast.
    return rows, np.sort(np.arange(j_lo, j_hi + 1) % n_az)


def _cast(
    rows: np.ndarray,
    cols: np.ndarray,
    grid: tuple[np.ndarray, ...],
    rel: np.ndarray,
    c2: np.ndarray,
    rad: np.ndarray,
    range_m: float,
    cos_inc_min: float,
    with_ids: bool,
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of every ray in a rows x cols block, kept if it returns.

    Returns the flat ray ids (if ``with_ids``: needed only to merge
    overlapping blocks, else None), ranges (m), sphere indices and unit
    directions (NED) of the rays whose nearest hit is within range and not
    too grazing, in ray order (row-major in the block). One compiled pass
    (:func:`_cast_block`).
    """
    _, _, cos_az, sin_az, cos_el, sin_el = grid
    ids, t, m, d = _cast_block(
        np.ascontiguousarray(rows, dtype=np.int64), np.ascontiguousarray(cols, dtype=np.int64),
        cos_az, sin_az, cos_el, sin_el, np.ascontiguousarray(rel, dtype=np.float64),
        np.ascontiguousarray(c2, dtype=np.float64), np.ascontiguousarray(rad, dtype=np.float64),
        float(range_m), float(cos_inc_min),
    )  # fmt: skip
    return (ids if with_ids else None), t, m, d


@njit(cache=True)
def _cast_block(rows, cols, cos_az, sin_az, cos_el, sin_el, rel, c2, rad, range_m, cos_inc_min):
    """:func:`_cast` on arrays: (ids, ranges, sphere indices, directions).

    Per ray, direction ``(cos_el cos_az, cos_el sin_az, -sin_el)`` (NED); per
    sphere, ``b = d . rel``, ``disc = b^2 - c2`` (c2 = |rel|^2 - r^2 > 0: the
    sensor is outside), a hit where ``disc >= 0`` and ``b > 0`` at the near
    root ``t = c2 / (b + sqrt(disc))`` (cancellation-free); the nearest hit
    wins (the first sphere on ties), and it returns if ``sqrt(disc) >=
    cos_inc_min r`` (cos of the incidence) and ``t <= range_m``. A grazing
    hit still occludes what lies behind it. The pole rows hold a single ray
    (azimuth 0). The arithmetic is that of the numpy form it replaced,
    operation for operation."""
    n_az, n_el = cos_az.size, cos_el.size
    nr, nc = rows.size, cols.size
    n_s = rel.shape[0]
    best_t = np.empty(nr * nc)
    best_m = np.empty(nr * nc, dtype=np.int64)
    keep = np.zeros(nr * nc, dtype=np.bool_)
    n_keep = 0
    for a in range(nr):
        i = rows[a]
        ce, dz = cos_el[i], -sin_el[i]
        pole = i == 0 or i == n_el - 1
        for k in range(nc):
            j = cols[k]
            dx, dy = ce * cos_az[j], ce * sin_az[j]
            bt, bm, ret = np.inf, -1, False
            for m in range(n_s):
                b = dx * rel[m, 0]
                b += dy * rel[m, 1]
                b += dz * rel[m, 2]
                disc = b * b
                disc -= c2[m]
                if disc >= 0.0 and b > 0.0:
                    sq = math.sqrt(disc)
                    t = c2[m] / (b + sq)
                    if t < bt:
                        bt, bm, ret = t, m, sq >= cos_inc_min * rad[m]
            q = a * nc + k
            ok = ret and bt <= range_m and (not pole or j == 0)
            best_t[q], best_m[q], keep[q] = bt, bm, ok
            n_keep += ok
    ids = np.empty(n_keep, dtype=np.int64)
    t_out = np.empty(n_keep)
    m_out = np.empty(n_keep, dtype=np.int64)
    dirs = np.empty((n_keep, 3))
    o = 0
    for a in range(nr):
        i = rows[a]
        ce, dz = cos_el[i], -sin_el[i]
        for k in range(nc):
            q = a * nc + k
            if keep[q]:
                j = cols[k]
                ids[o] = i * n_az + j
                t_out[o], m_out[o] = best_t[q], best_m[q]
                dirs[o, 0], dirs[o, 1], dirs[o, 2] = ce * cos_az[j], ce * sin_az[j], dz
                o += 1
    return ids, t_out, m_out, dirs


def _rows_cols(
    el_lo: float, el_hi: float, az_lo: float | None, az_hi: float | None, n_az: int, n_el: int
) -> tuple[np.ndarray, np.ndarray]:
    """Rows and ascending columns of the rays with elevation in [el_lo, el_hi]
    and azimuth in [az_lo, az_hi] (rad; None: the full circle), padded."""
    step_el = math.pi / (n_el - 1)
    lo = max(math.floor((el_lo - _WINDOW_PAD_RAD + 0.5 * math.pi) / step_el), 0)
    hi = min(math.ceil((el_hi + _WINDOW_PAD_RAD + 0.5 * math.pi) / step_el), n_el - 1)
    rows = np.arange(lo, hi + 1)
    if az_lo is None or az_hi is None:
        return rows, np.arange(n_az)
    step_az = 2.0 * math.pi / n_az
    j_lo = math.floor((az_lo - _WINDOW_PAD_RAD) / step_az)
    j_hi = math.ceil((az_hi + _WINDOW_PAD_RAD) / step_az)
    if j_hi - j_lo + 1 >= n_az:
        return rows, np.arange(n_az)
    return rows, np.sort(np.arange(j_lo, j_hi + 1) % n_az)


def _prism_window(
    static: Cylinder | Box, o: np.ndarray, n_az: int, n_el: int
) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of every ray that can hit a vertical prism (a
    cylinder or a yawed box): its footprint's azimuth interval (exact for a
    convex footprint seen from outside) times the elevations spanned by its z
    range over the footprint's nearest and farthest horizontal distances."""
    if isinstance(static, Cylinder):
        cx, cy = static.base[0] - o[0], static.base[1] - o[1]
        d_h = math.hypot(cx, cy)
        rho_min, rho_max = max(d_h - static.radius, 0.0), d_h + static.radius
        if d_h > static.radius:
            az_c = math.atan2(cy, cx)
            w = math.asin(static.radius / d_h)
            az_lo, az_hi = az_c - w, az_c + w
        else:
            az_lo = az_hi = None
    else:
        corners = static.corners_xy() - o[:2]
        rho_max = float(np.max(np.hypot(corners[:, 0], corners[:, 1])))
        c, s = math.cos(math.radians(static.yaw_deg)), math.sin(math.radians(static.yaw_deg))
        rx, ry = o[0] - static.center[0], o[1] - static.center[1]
        qx = abs(c * rx + s * ry) - 0.5 * static.size[0]
        qy = abs(-s * rx + c * ry) - 0.5 * static.size[1]
        rho_min = math.hypot(max(qx, 0.0), max(qy, 0.0))
        if rho_min > 0.0:
            # Seen from outside, a convex polygon spans less than pi in
            # azimuth, its extremes at vertices.
            az_c = math.atan2(-ry, -rx)
            rel = np.arctan2(corners[:, 1], corners[:, 0]) - az_c
            rel = (rel + math.pi) % (2.0 * math.pi) - math.pi
            az_lo, az_hi = az_c + float(rel.min()), az_c + float(rel.max())
        else:
            az_lo = az_hi = None
    z_top, z_bot = static.z_range
    up_top, up_bot = o[2] - z_top, o[2] - z_bot  # heights above the sensor, m
    el_hi = math.atan2(up_top, rho_min if up_top >= 0.0 else rho_max)
    el_lo = math.atan2(up_bot, rho_max if up_bot >= 0.0 else rho_min)
    return _rows_cols(el_lo, el_hi, az_lo, az_hi, n_az, n_el)


def _block_dirs(
    rows: np.ndarray, cols: np.ndarray, grid: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Direction components of a rows x cols block (dz broadcast by row)."""
    _, _, cos_az, sin_az, cos_el, sin_el = grid
    ce = cos_el[rows][:, None]
    return ce * cos_az[cols][None, :], ce * sin_az[cols][None, :], -sin_el[rows][:, None]


def _cast_with_statics(
    o: np.ndarray,
    rel: np.ndarray,
    dist: np.ndarray,
    rad: np.ndarray,
    c2: np.ndarray,
    active: np.ndarray,
    statics: list[StaticPrimitive],
    grid: tuple[np.ndarray, ...],
    range_m: float,
    cos_inc_min: float,
    windowed: bool,
    az_res_deg: float,
    el_res_deg: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest returning hit of every ray among spheres and static primitives.

    Each surface is intersected with the rays of its own window, which holds
    every ray that can HIT it within range (not only those that return, so
    that grazing hits occlude what lies behind them); the nearest hit of each
    ray is kept on a dense per-ray array of the whole grid. Returns the
    ranges (m), hit codes and unit directions (NED) of the returning rays, in
    ray order.
    """
    _, _, cos_az, sin_az, cos_el, sin_el = grid
    n_az, n_el = cos_az.size, cos_el.size
    dirs_grid = _grid_dirs(az_res_deg, el_res_deg)
    all_rows, all_cols = np.arange(n_el), np.arange(n_az)
    best_t = np.full(n_az * n_el, np.inf)
    best_code = np.empty(n_az * n_el, dtype=np.int64)  # read only where a hit was written
    best_ret = np.zeros(n_az * n_el, dtype=bool)

    def merge(rows, cols, t, ret, code):
        ids = (rows[:, None] * n_az + cols[None, :]).ravel()
        t = np.broadcast_to(t, (rows.size, cols.size)).ravel()
        sel = np.flatnonzero(t <= range_m)
        ids, t = ids.take(sel), t.take(sel)
        better = t < best_t.take(ids)
        w = ids[better]
        best_t[w] = t[better]
        best_code[w] = code
        best_ret[w] = np.broadcast_to(ret, (rows.size, cols.size)).ravel().take(sel)[better]

    # The ground first: its block is most of the lower hemisphere, written
    # without comparison while the grid is still empty.
    first = True
    for j, s in enumerate(statics):
        if not isinstance(s, GroundPlane):
            continue
        nx, ny, nz = s.normal
        h = nx * o[0] + ny * o[1] + nz * o[2] + s.offset_m  # sensor height above it, m
        if not 0.0 < h < range_m:
            continue  # sensor on or below the ground (ignored), or ground out of range
        # Largest -n.d over a row's azimuths is sin(slope - el): rows that can
        # hit within range have it >= h / range_m.
        slope = math.radians(s.slope_deg)
        reach = math.sin(slope) * cos_el - math.cos(slope) * sin_el
        rows = np.flatnonzero(reach >= h / range_m - 1e-12) if windowed else all_rows
        if rows.size == 0:
            continue
        rows = np.arange(rows[0], rows[-1] + 1)
        if s.slope_deg == 0.0:
            cos_i = -sin_el[rows]  # -n . d, row by row
            with np.errstate(divide="ignore"):
                t_row = np.where(cos_i > 0.0, h / np.where(cos_i > 0.0, cos_i, 1.0), np.inf)
            t = np.repeat(t_row, n_az)
            ret = np.repeat(cos_i >= cos_inc_min, n_az)
        else:
            dx, dy, dz = _block_dirs(rows, all_cols, grid)
            t, cos_i = s._entry(o, dx, dy, dz)
            t, ret = t.ravel(), (cos_i >= cos_inc_min).ravel()
        code = static_hit_code(j, s)
        if first:
            sl = slice(rows[0] * n_az, (rows[-1] + 1) * n_az)
            best_t[sl] = t
            best_ret[sl] = ret
            best_code[sl] = code
            first = False
        else:
            merge(rows, all_cols, t, ret, code)

    for k in active:
        if windowed:
            # Every ray that hits the sphere within range (sin_inc = 1).
            rows, cols = _window(rel[k], float(dist[k]), float(rad[k]), range_m, 1.0, n_az, n_el)
        else:
            rows, cols = all_rows, all_cols
        dx, dy, dz = _block_dirs(rows, cols, grid)
        cx, cy, cz = rel[k]
        # Same arithmetic as _cast, so sphere ranges are bit-identical.
        b = dx * cx
        b += dy * cy
        b += dz * cz
        disc = b * b
        disc -= c2[k]
        hit = (disc >= 0.0) & (b > 0.0)
        sq = np.sqrt(disc, out=np.zeros(b.shape), where=hit)
        b += sq
        t = np.divide(c2[k], b, out=np.full(b.shape, np.inf), where=hit)
        merge(rows, cols, t, sq >= cos_inc_min * rad[k], int(k))

    for j, s in enumerate(statics):
        if isinstance(s, GroundPlane):
            continue
        sd = s._distance_scalar(float(o[0]), float(o[1]), float(o[2]))
        if not 0.0 < sd < range_m:
            continue  # sensor inside (ignored) or the solid wholly out of range
        rows, cols = _prism_window(s, o, n_az, n_el) if windowed else (all_rows, all_cols)
        dx, dy, dz = _block_dirs(rows, cols, grid)
        t, cos_i = s._entry(o, dx, dy, dz)
        merge(rows, cols, t, cos_i >= cos_inc_min, static_hit_code(j, s))

    # Pole rows hold a single ray (azimuth 0).
    best_ret[1:n_az] = False
    best_ret[(n_el - 1) * n_az + 1 :] = False
    flat = np.flatnonzero(best_ret & (best_t <= range_m))
    d = dirs_grid.take(flat, axis=0)
    return best_t.take(flat), best_code.take(flat), d


def lidar_scan(
    origin: np.ndarray,
    centers: np.ndarray,
    radii: np.ndarray,
    params: LidarParams,
    time_s: float = 0.0,
    rng: np.random.Generator | None = None,
    *,
    windowed: bool = True,
    statics: Sequence[StaticPrimitive] | None = None,
) -> Scan:
    """Scan spherical obstacles from one sensor position.

    Parameters
    ----------
    origin : array_like, shape (3,)
        Sensor position, NED world frame, m.
    centers : array_like, shape (M, 3)
        Sphere centres, NED world frame, m (M may be 0).
    radii : array_like, shape (M,)
        Sphere radii, m (> 0).
    params : LidarParams
        Range, grid resolution, noise and dropout.
    time_s : float
        Scan time stamped on the result, s.
    rng : numpy.random.Generator, optional
        Source of range noise and dropout; required when
        ``params.range_noise_std_m`` or ``params.dropout_prob`` is non-zero.
    windowed : bool
        Cast only the rays in the angular windows of the spheres and statics
        (default). False casts every ray of the grid; the result is identical
        and much slower (for validation).
    statics : sequence of GroundPlane, Cylinder or Box, optional
        Static world (:mod:`tubeavoid.world.static`), intersected exactly
        with the spheres: nearest hit wins, the incidence cutoff and range
        gate apply to every surface. None (default) or empty: spheres only,
        the same result as without the argument. A static containing the
        sensor (signed distance <= 0; for the ground: sensor on or below it)
        is ignored, as a sphere is.

    Returns
    -------
    Scan
        Points in the NED world frame (m), ordered by ray index, with
        ``hit_index`` the index into ``centers`` of the sphere each point
        lies on, -2 (:data:`~tubeavoid.world.static.GROUND_HIT`) for a point
        on a ground plane and ``-(3 + j)`` for a point on ``statics[j]``
        (:func:`~tubeavoid.world.static.static_hit_code`).

    Raises
    ------
    ValueError
        On bad shapes or parameters, or when noise or dropout is enabled
        without ``rng``.
    """
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError("origin must be a finite 3-vector")
    cen = np.asarray(centers, dtype=float).reshape(-1, 3)
    rad = np.asarray(radii, dtype=float).reshape(-1)
    if rad.shape[0] != cen.shape[0]:
        raise ValueError("centers and radii must describe the same number of spheres")
    if np.any(~(rad > 0.0)) or not np.all(np.isfinite(cen)):
        raise ValueError("radii must be positive and centres finite")
    range_m = float(params.range_m)
    sigma = float(params.range_noise_std_m)
    p_drop = float(params.dropout_prob)
    if not range_m > 0.0:
        raise ValueError("range_m must be positive")
    if not sigma >= 0.0 or not 0.0 <= p_drop <= 1.0:
        raise ValueError("range_noise_std_m must be >= 0 and dropout_prob in [0, 1]")
    inc_max = float(params.max_incidence_deg)
    if not 0.0 < inc_max <= 90.0:
        raise ValueError("max_incidence_deg must be in (0, 90]")
    # At 90 degrees every hit returns, the tangent ray (cos = 0) included.
    cos_inc = 0.0 if inc_max == 90.0 else math.cos(math.radians(inc_max))
    sin_inc = math.sin(math.radians(inc_max))
    if (sigma > 0.0 or p_drop > 0.0) and rng is None:
        raise ValueError("an explicit numpy.random.Generator is required for noise or dropout")

    grid = _grid(float(params.azimuth_resolution_deg), float(params.elevation_resolution_deg))
    n_az, n_el = grid[0].size, grid[1].size

    rel = cen - o
    dist = np.sqrt(np.einsum("ij,ij->i", rel, rel))
    c2 = dist * dist - rad * rad
    # Spheres containing the sensor are ignored (module docstring); spheres
    # wholly beyond range cannot return.
    active = np.flatnonzero((c2 > 0.0) & (dist - rad < range_m))
    rel_a, c2_a, rad_a = rel[active], c2[active], rad[active]

    statics = [] if statics is None else list(statics)
    for s in statics:
        if not isinstance(s, GroundPlane | Cylinder | Box):
            raise ValueError(f"statics must be GroundPlane, Cylinder or Box, got {s!r}")
    if statics:
        t, m, d = _cast_with_statics(
            o, rel, dist, rad, c2, active, statics, grid, range_m, cos_inc, windowed,
            float(params.azimuth_resolution_deg), float(params.elevation_resolution_deg),
        )
        return _finish(o, t, m, d, sigma, p_drop, range_m, rng, time_s)

    ids_l, t_l, m_l, d_l = [], [], [], []
    if active.size:
        if windowed:
            blocks = [
                _window(rel[k], float(dist[k]), float(rad[k]), range_m, sin_inc, n_az, n_el)
                for k in active
            ]
        else:
            blocks = [(np.arange(n_el), np.arange(n_az))]
        merge = len(blocks) > 1
        for rows, cols in blocks:
            ids, t, m, d = _cast(rows, cols, grid, rel_a, c2_a, rad_a, range_m, cos_inc, merge)
            ids_l.append(ids)
            t_l.append(t)
            m_l.append(m)
            d_l.append(d)
    if ids_l:
        if len(blocks) == 1:
            # One block (columns ascending, see _window): unique and in ray order.
            t, m, d = t_l[0], active[m_l[0]], d_l[0]
        else:
            ids = np.concatenate(ids_l)
            # Overlapping windows cast some rays twice; one return per ray, in ray order.
            _, first = np.unique(ids, return_index=True)
            t = np.concatenate(t_l)[first]
            m = active[np.concatenate(m_l)[first]]
            d = np.concatenate(d_l)[first]
    else:
        t = np.zeros(0)
        m = np.zeros(0, dtype=np.int64)
        d = np.zeros((0, 3))

    return _finish(o, t, m, d, sigma, p_drop, range_m, rng, time_s)


def _finish(
    o: np.ndarray,
    t: np.ndarray,
    m: np.ndarray,
    d: np.ndarray,
    sigma: float,
    p_drop: float,
    range_m: float,
    rng: np.random.Generator | None,
    time_s: float,
) -> Scan:
    """Range noise, dropout and the points of the returns (ray order)."""
    n = t.size
    keep = None
    if sigma > 0.0:
        t = t + rng.normal(0.0, sigma, n)
        keep = (t > 0.0) & (t <= range_m)
    if p_drop > 0.0:
        kept = rng.random(n) >= p_drop
        keep = kept if keep is None else keep & kept
    if keep is not None and not keep.all():
        # take() on indices: much faster than boolean indexing of (n, 3).
        idx = np.flatnonzero(keep)
        t, m, d = t.take(idx), m.take(idx), d.take(idx, axis=0)
    # In place (d is this scan's own array): points = o + t d.
    points = np.multiply(d, t[:, None], out=d)
    points += o
    return Scan(time_s=float(time_s), origin=o.copy(), points=points, hit_index=m.astype(np.int64))
