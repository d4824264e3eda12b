"""Static world: ray intersection and distances of the ground, cylinders and
boxes against closed forms; the LiDAR with statics (occlusion, range,
incidence, windows, hit codes)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.params import LidarParams
from tubeavoid.world import (
    GROUND_HIT,
    Box,
    Cylinder,
    GroundPlane,
    lidar_scan,
    ray_grid,
    static_distances,
    static_hit_code,
    static_index,
    static_separation,
)

P = LidarParams()
COARSE = LidarParams(azimuth_resolution_deg=1.0, elevation_resolution_deg=1.0)
NONE3 = np.zeros((0, 3))
NONE = np.zeros(0)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _sphere_trace(prim, o, d, t_max=60.0):
    """First hit along a ray by sphere tracing the exact signed distance:
    independent of the analytic intersection."""
    t = 0.0
    for _ in range(100000):
        dist = float(prim.signed_distance(o + t * d)[0])
        if dist < 1e-10:
            return t
        t += dist
        if t > t_max:
            return math.inf
    raise AssertionError("sphere tracing did not converge")


# ---------------------------------------------------------------- ground plane


def test_ground_plane_flat_closed_form():
    g = GroundPlane(5.0)
    np.testing.assert_allclose(g.normal, [0.0, 0.0, -1.0])
    assert g.offset_m == 5.0
    d = np.array([_unit([1, 0, 1]), _unit([0.3, -0.2, 1.0]), [0, 0, 1.0], _unit([1, 0, 0]),
                  _unit([1, 1, -1])])
    t, n = g.intersect([0.0, 0.0, 0.0], d)
    np.testing.assert_allclose(t[:3], 5.0 / d[:3, 2], rtol=1e-15)
    assert np.isinf(t[3]) and np.isinf(t[4])  # horizontal, upward
    np.testing.assert_allclose(n[:3], np.tile([0, 0, -1.0], (3, 1)))
    assert np.all(np.isnan(n[3:]))
    # Signed distance: positive above (smaller z), negative below.
    np.testing.assert_allclose(g.signed_distance([[1, 2, 0.0], [0, 0, 7.5], [9, -4, 5.0]]),
                               [5.0, -2.5, 0.0])
    # From below the ground no ray hits.
    t_b, _ = g.intersect([0, 0, 6.0], d)
    assert np.all(np.isinf(t_b))


def test_ground_plane_slope_closed_form():
    s, az = 4.0, 30.0
    g = GroundPlane(6.0, slope_deg=s, slope_azimuth_deg=az)
    tan_s = math.tan(math.radians(s))
    u = np.array([math.cos(math.radians(az)), math.sin(math.radians(az))])
    # The ground rises along the azimuth: z falls by tan(s) per metre.
    assert g.height_at(10 * u[0], 10 * u[1]) == pytest.approx(6.0 - 10 * tan_s, abs=1e-12)
    assert g.height_at(-10 * u[0], -10 * u[1]) == pytest.approx(6.0 + 10 * tan_s, abs=1e-12)
    assert g.normal[2] == pytest.approx(-math.cos(math.radians(s)))
    np.testing.assert_allclose(np.linalg.norm(g.normal), 1.0)
    # Points on the height field are on the plane; above it by dz: dz cos(s).
    xy = np.random.default_rng(1).uniform(-20, 20, (50, 2))
    zg = g.height_at(xy[:, 0], xy[:, 1])
    on = np.column_stack([xy, zg])
    np.testing.assert_allclose(g.signed_distance(on), 0.0, atol=1e-12)
    np.testing.assert_allclose(g.signed_distance(on - [0, 0, 1.5]),
                               1.5 * math.cos(math.radians(s)), atol=1e-12)
    # Ray hits: the hit lies on the height field; closed form t = h / (-n . d).
    o = np.array([1.0, -2.0, 0.5])
    d = np.array([_unit(v) for v in ([1, 0, 0.5], [-1, 2, 1.0], [0, 0, 1.0], [-3, -1, 0.5])])
    # Shallower than the plane along the uphill direction: it never meets it.
    assert np.isinf(g.intersect(o, [[-3.0, -1.0, 0.2]])[0][0])
    assert -(_unit([-3.0, -1.0, 0.2]) @ g.normal) < 0.0
    t, n = g.intersect(o, d)
    h_o = g.signed_distance(o)[0]
    np.testing.assert_allclose(t, h_o / -(d @ g.normal), rtol=1e-13)
    hit = o + t[:, None] * d
    np.testing.assert_allclose(hit[:, 2], g.height_at(hit[:, 0], hit[:, 1]), atol=1e-12)
    np.testing.assert_allclose(n, np.tile(g.normal, (4, 1)))


# ---------------------------------------------------------------- cylinder


def test_cylinder_side_hits_closed_form():
    cyl = Cylinder((0.0, 0.0, 5.0), 1.0, 4.0)  # z in [1, 5]
    assert cyl.z_range == (1.0, 5.0)
    o = np.array([-10.0, 0.0, 3.0])
    offsets = np.array([0.0, 0.5, -0.9])
    d = np.array([[1.0, 0, 0]] * 3)
    t = np.empty(3)
    nrm = np.empty((3, 3))
    for i, y0 in enumerate(offsets):
        t[i], nrm[i] = (a[0] for a in cyl.intersect(o + [0, y0, 0], d[:1]))
    np.testing.assert_allclose(t, 10.0 - np.sqrt(1.0 - offsets**2), rtol=1e-14)
    np.testing.assert_allclose(nrm, np.column_stack([-np.sqrt(1 - offsets**2), offsets,
                                                     np.zeros(3)]), atol=1e-14)
    # An oblique ray through the side: x = -10 + s cos a, z = 3 + s sin a.
    a = math.radians(10.0)
    dd = np.array([[math.cos(a), 0.0, math.sin(a)]])
    t1, n1 = cyl.intersect(o, dd)
    assert t1[0] == pytest.approx(9.0 / math.cos(a), rel=1e-14)
    np.testing.assert_allclose(n1[0], [-1.0, 0.0, 0.0], atol=1e-14)
    # Misses: passing beside, passing over the top, pointing away.
    for oo, dv in (([-10, 1.01, 3], [1, 0, 0]), ([-10, 0, 0.5], [1, 0, 0]),
                   ([-10, 0, 3], [-1, 0, 0])):
        tm, nm = cyl.intersect(oo, [dv])
        assert np.isinf(tm[0]) and np.all(np.isnan(nm[0]))


def test_cylinder_caps_closed_form():
    cyl = Cylinder((2.0, -1.0, 0.0), 1.0, 2.0)  # z in [-2, 0]
    # Straight down onto the top cap and straight up into the bottom cap.
    t, n = cyl.intersect([2.3, -0.8, -10.0], [[0, 0, 1.0]])
    assert t[0] == pytest.approx(8.0) and np.allclose(n[0], [0, 0, -1])
    t, n = cyl.intersect([2.3, -0.8, 4.0], [[0, 0, -1.0]])
    assert t[0] == pytest.approx(4.0) and np.allclose(n[0], [0, 0, 1])
    # Inclined, entering through the top cap: from (x0 - 4.5, y0, -4) along
    # (1, 0, 1)/sqrt(2) the ray reaches z = -2 at x = x0 - 0.5 (inside r).
    t, n = cyl.intersect([2.0 - 2.5, -1.0, -4.0], [_unit([1, 0, 1])])
    assert t[0] == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-14)
    np.testing.assert_allclose(n[0], [0, 0, -1])
    # Same ray lower: enters through the side at x = x0 - 1, z = -1.5.
    t, n = cyl.intersect([2.0 - 1.5, -1.0, -2.0], [_unit([1, 0, 1])])
    assert t[0] == pytest.approx(0.5 * math.sqrt(2.0), rel=1e-14)
    np.testing.assert_allclose(n[0], [-1, 0, 0], atol=1e-14)
    # A vertical ray outside the radius misses; from inside the solid, no hit.
    assert np.isinf(cyl.intersect([3.5, -1.0, -10.0], [[0, 0, 1.0]])[0][0])
    assert np.isinf(cyl.intersect([2.0, -1.0, -1.0], [[1.0, 0, 0]])[0][0])


def test_cylinder_signed_distance_closed_form():
    cyl = Cylinder((0.0, 0.0, 5.0), 1.0, 4.0)  # z in [1, 5]
    pts = np.array([
        [3.0, 0.0, 3.0],    # beside the side: 2
        [0.3, 0.4, -1.0],   # above the top cap: 2
        [0.0, 0.0, 8.0],    # below the base: 3
        [4.0, 0.0, -3.0],   # beyond the top rim: hypot(3, 4)
        [0.0, 0.0, 3.0],    # centre: -min(1, 2)
        [0.0, 0.5, 1.2],    # inside near the top: -0.2
        [0.95, 0.0, 3.0],   # inside near the side: -0.05
    ])
    np.testing.assert_allclose(cyl.signed_distance(pts), [2, 2, 3, 5, -1, -0.2, -0.05],
                               atol=1e-12)
    np.testing.assert_allclose([cyl._distance_scalar(*p) for p in pts],
                               cyl.signed_distance(pts), atol=1e-14)


# ---------------------------------------------------------------- box


def test_box_closed_form_with_yaw():
    box = Box((10.0, 0.0, 0.0), (2.0, 4.0, 6.0), yaw_deg=90.0)
    # Turned 90 degrees: 4 m along world x, 2 m along world y.
    t, n = box.intersect(np.zeros(3), [[1.0, 0, 0]])
    assert t[0] == pytest.approx(8.0, rel=1e-14)
    np.testing.assert_allclose(n[0], [-1, 0, 0], atol=1e-15)
    t, n = box.intersect([10.0, -5.0, 0.0], [[0, 1.0, 0]])
    assert t[0] == pytest.approx(4.0, rel=1e-14)
    np.testing.assert_allclose(n[0], [0, -1, 0], atol=1e-15)
    t, n = box.intersect([10.5, 0.3, -10.0], [[0, 0, 1.0]])
    assert t[0] == pytest.approx(7.0) and np.allclose(n[0], [0, 0, -1])
    # 45 degrees, square footprint 2 x 2: a ray along +x at y = 0.1 enters the
    # face with normal y' = (-sin 45, cos 45): -(t - 10) s + 0.1 c = 1.
    b45 = Box((10.0, 0.0, 0.0), (2.0, 2.0, 2.0), yaw_deg=45.0)
    t, n = b45.intersect([0.0, 0.1, 0.0], [[1.0, 0, 0]])
    assert t[0] == pytest.approx(10.0 + 0.1 - math.sqrt(2.0), rel=1e-14)
    np.testing.assert_allclose(n[0], [-math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=1e-14)
    # Misses and the inside.
    assert np.isinf(b45.intersect([0.0, 1.5, 0.0], [[1.0, 0, 0]])[0][0])
    assert np.isinf(b45.intersect([0.0, 0.0, -1.01], [[1.0, 0, 0]])[0][0])
    assert np.isinf(b45.intersect([10.0, 0.0, 0.0], [[1.0, 0, 0]])[0][0])


def test_box_signed_distance_closed_form():
    box = Box((1.0, 2.0, 3.0), (2.0, 4.0, 6.0), yaw_deg=30.0)
    rot = box.rotation
    local = np.array([
        [3.0, 0.0, 0.0],     # off the +x face: 2
        [0.0, -2.5, 0.0],    # off the -y face: 0.5
        [0.0, 0.0, 4.0],     # below the bottom: 1
        [2.0, 3.0, 4.0],     # beyond a corner: sqrt(1 + 1 + 1)
        [0.0, 0.0, 0.0],     # centre: -1
        [0.8, 0.0, 0.0],     # inside near +x: -0.2
    ])
    pts = local @ rot.T + np.array(box.center)
    np.testing.assert_allclose(box.signed_distance(pts), [2, 0.5, 1, math.sqrt(3), -1, -0.2],
                               atol=1e-12)
    np.testing.assert_allclose([box._distance_scalar(*p) for p in pts],
                               box.signed_distance(pts), atol=1e-13)
    np.testing.assert_allclose(box.corners_xy()[0], (np.array([1.0, 2.0]) @ rot[:2, :2].T
                                                     + [1.0, 2.0]), atol=1e-14)


prims = st.one_of(
    st.builds(lambda x, y, z, r, h: Cylinder((x, y, z), r, h), st.floats(-8, 8), st.floats(-8, 8),
              st.floats(-4, 8), st.floats(0.1, 3), st.floats(0.2, 12)),
    st.builds(lambda x, y, z, a, b, c, yaw: Box((x, y, z), (a, b, c), yaw), st.floats(-8, 8),
              st.floats(-8, 8), st.floats(-4, 4), st.floats(0.2, 6), st.floats(0.2, 6),
              st.floats(0.2, 6), st.floats(-180, 180)),
    st.builds(lambda z, s, a: GroundPlane(z, s, a), st.floats(0.5, 10), st.floats(0, 20),
              st.floats(0, 360)),
)


@settings(max_examples=60, deadline=None)
@given(prim=prims, seed=st.integers(0, 2**31))
def test_intersection_agrees_with_sphere_tracing(prim, seed):
    """Analytic entries agree with sphere tracing the exact signed distance,
    lie on the surface, and their normals are unit, outward and equal to the
    distance's gradient."""
    rng = np.random.default_rng(seed)
    o = rng.uniform(-12, 12, 3)
    o[2] = rng.uniform(-8, 0)
    if prim.signed_distance(o)[0] <= 0.05:
        return
    # Rays aimed near the primitive (and some anywhere).
    if isinstance(prim, GroundPlane):
        target = np.column_stack([rng.uniform(-15, 15, (40, 2)), np.full(40, prim.ground_z_m)])
    else:
        c = np.array(prim.base if isinstance(prim, Cylinder) else prim.center)
        target = c + rng.normal(0, 3.0, (40, 3))
    d = np.vstack([target - o, rng.normal(size=(10, 3))])
    d /= np.linalg.norm(d, axis=1)[:, None]
    t, n = prim.intersect(o, d)
    for i in range(d.shape[0]):
        ref = _sphere_trace(prim, o, d[i])
        if math.isinf(ref) or math.isinf(t[i]):
            # Sphere tracing may just miss a grazing hit, never the reverse.
            assert math.isinf(ref) or ref > 55.0 or t[i] == pytest.approx(ref, abs=1e-6)
            continue
        assert t[i] == pytest.approx(ref, abs=1e-6)
    hit = np.isfinite(t)
    if not hit.any():
        return
    p = o + t[hit, None] * d[hit]
    np.testing.assert_allclose(prim.signed_distance(p), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(n[hit], axis=1), 1.0, atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", n[hit], d[hit]) <= 1e-12)  # facing the ray
    # Outward: stepping along the normal leaves the solid by the step.
    np.testing.assert_allclose(prim.signed_distance(p + 1e-4 * n[hit]), 1e-4, atol=2e-7)


# ---------------------------------------------------------------- separation


def test_static_separation_and_distances():
    statics = [GroundPlane(5.0), Cylinder((6.0, 0.0, 5.0), 0.5, 12.0),
               Box((0.0, -4.0, 0.0), (2.0, 2.0, 2.0))]
    assert static_separation([0, 0, 0], statics) == pytest.approx(3.0)  # box face at y = -3
    assert static_separation([0, 0, 4.2], statics) == pytest.approx(0.8)  # the ground
    assert static_separation([5.0, 0.0, 0.0], statics) == pytest.approx(0.5)  # the pole
    assert static_separation([6.0, 0.0, 0.0], statics) == pytest.approx(-0.5)  # inside
    assert static_separation([0, 0, 0], []) == math.inf
    pts = np.array([[0, 0, 0.0], [0, 0, 4.2], [5.0, 0, 0]])
    dist = static_distances(pts, statics)
    assert dist.shape == (3, 3)
    np.testing.assert_allclose(dist.min(axis=1), [3.0, 0.8, 0.5])
    np.testing.assert_allclose(dist[:, 0], [5.0, 0.8, 5.0])
    assert static_distances(pts, []).shape == (3, 0)


def test_validation_and_codes():
    with pytest.raises(ValueError, match="radius"):
        Cylinder((0, 0, 0), -1.0, 2.0)
    with pytest.raises(ValueError, match="height"):
        Cylinder((0, 0, 0), 1.0, 0.0)
    with pytest.raises(ValueError, match="base"):
        Cylinder((0, 0), 1.0, 1.0)
    with pytest.raises(ValueError, match="size"):
        Box((0, 0, 0), (1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="yaw_deg"):
        Box((0, 0, 0), (1.0, 1.0, 1.0), yaw_deg=400.0)
    with pytest.raises(ValueError, match="slope_deg"):
        GroundPlane(5.0, slope_deg=45.0)
    with pytest.raises(ValueError, match="ground_z_m"):
        GroundPlane(float("nan"))
    g, c = GroundPlane(3.0), Cylinder((0, 0, 3.0), 0.2, 4.0)
    assert static_hit_code(0, g) == GROUND_HIT == -2
    assert static_hit_code(1, c) == -4 and static_index(-4) == 1
    np.testing.assert_array_equal(static_index(np.array([-3, -7])), [0, 4])


# ---------------------------------------------------------------- LiDAR


def _ground_rows(h, par):
    """Rows (elevations) whose rays return from a flat ground h below."""
    az, el = ray_grid(par)
    depression = -np.sin(el)
    cos_min = math.cos(math.radians(par.max_incidence_deg))
    ok = (depression >= cos_min) & (depression > 0) & (h / np.where(depression > 0, depression, 1)
                                                       <= par.range_m)
    rows = np.flatnonzero(ok)
    return rows, az.size, el.size


@pytest.mark.parametrize("h", [3.0, 5.0, 10.0])
def test_ground_scan_on_plane_within_range(h):
    origin = np.array([2.0, -1.0, 0.0])
    scan = lidar_scan(origin, NONE3, NONE, P, statics=[GroundPlane(h)])
    assert np.all(scan.hit_index == GROUND_HIT)
    # Exactly on the plane, within range, within the incidence cutoff.
    np.testing.assert_allclose(scan.points[:, 2], h, rtol=0, atol=1e-9)
    rng_pt = np.linalg.norm(scan.points - origin, axis=1)
    assert rng_pt.max() <= P.range_m
    u = (scan.points - origin) / rng_pt[:, None]
    assert u[:, 2].min() >= math.cos(math.radians(P.max_incidence_deg)) - 1e-12
    # Every ray that can return does: the analytic count (one ray in the nadir row).
    rows, n_az, n_el = _ground_rows(h, P)
    expected = sum(1 if r in (0, n_el - 1) else n_az for r in rows)
    assert scan.points.shape[0] == expected
    # With the defaults the cutoff (depression >= 30 deg) binds up to h = 10 m:
    # the nadir ray and the rows at depressions 30.5 .. 89.5 deg (the 30 deg
    # row lies exactly on the cutoff, cos 60 deg rounding above sin 30 deg).
    assert expected == 119 * 720 + 1
    # Horizontal reach: h / tan(30 deg), within the range.
    reach = np.hypot(*(scan.points[:, :2] - origin[:2]).T).max()
    assert reach <= min(h / math.tan(math.radians(30.0)), math.sqrt(P.range_m**2 - h**2)) + 1e-9
    # Far ground (beyond range) returns nothing.
    assert lidar_scan(origin, NONE3, NONE, P, statics=[GroundPlane(20.0)]).points.shape == (0, 3)


def test_ground_scan_slope():
    g = GroundPlane(5.0, slope_deg=3.0, slope_azimuth_deg=40.0)
    origin = np.array([1.0, 2.0, -0.5])
    scan = lidar_scan(origin, NONE3, NONE, P, statics=[g])
    assert scan.points.shape[0] > 80000
    np.testing.assert_allclose(g.signed_distance(scan.points), 0.0, atol=1e-9)
    assert np.linalg.norm(scan.points - origin, axis=1).max() <= P.range_m
    full = lidar_scan(origin, NONE3, NONE, P, statics=[g], windowed=False)
    np.testing.assert_array_equal(scan.points, full.points)


def test_pole_hides_sphere_and_sphere_hides_pole():
    origin = np.zeros(3)
    sphere_c, sphere_r = np.array([[15.0, 0.0, 0.0]]), [2.0]
    pole = Cylinder((8.0, 0.0, 5.0), 0.5, 10.0)  # z in [-5, 5]
    alone = lidar_scan(origin, sphere_c, sphere_r, P)
    both = lidar_scan(origin, sphere_c, sphere_r, P, statics=[pole])
    n_pole = np.count_nonzero(both.hit_index == -3)
    n_sph = np.count_nonzero(both.hit_index == 0)
    assert n_pole > 500 and 0 < n_sph < alone.points.shape[0]
    # The sphere's missing points are exactly those whose ray meets the pole first.
    u = alone.points / np.linalg.norm(alone.points, axis=1)[:, None]
    t_pole, _ = pole.intersect(origin, u)
    hidden = t_pole < np.linalg.norm(alone.points, axis=1)
    assert hidden.sum() > 50
    assert n_sph == alone.points.shape[0] - hidden.sum()
    np.testing.assert_array_equal(both.points[both.hit_index == 0], alone.points[~hidden])
    # The pole lies on its surface; its shadow region holds no sphere point.
    np.testing.assert_allclose(pole.signed_distance(both.points[both.hit_index == -3]), 0.0,
                               atol=1e-9)
    # Reversed: a sphere in front of the pole hides part of it.
    pole_far = Cylinder((16.0, 0.0, 5.0), 0.5, 10.0)
    p_alone = lidar_scan(origin, NONE3, NONE, P, statics=[pole_far])
    p_both = lidar_scan(origin, [[8.0, 0.0, 0.0]], [1.0], P, statics=[pole_far])
    n_far = np.count_nonzero(p_both.hit_index == -3)
    assert 0 < n_far < p_alone.points.shape[0]
    q = p_both.points[p_both.hit_index == -3]
    # No remaining pole point has its ray through the sphere.
    u = q / np.linalg.norm(q, axis=1)[:, None]
    b = u @ np.array([8.0, 0.0, 0.0])
    assert np.all(b * b - (64.0 - 1.0) < 0.0)


def test_scene_nearest_hit_and_windows():
    """Ground, poles, a yawed box, a sphere resting on the ground and a free
    one: every point is on the surface it is labelled with, nothing lies in
    front of it along its ray, the incidence cutoff holds on every surface,
    and the windowed scan equals the all-rays scan."""
    h = 4.0
    statics = [
        GroundPlane(h),
        Cylinder((6.0, 2.0, h), 0.3, 12.0),
        Cylinder((-7.0, -5.0, h), 0.2, 3.0),
        Box((4.0, -8.0, h - 2.0), (6.0, 0.4, 4.0), yaw_deg=30.0),
        Box((-3.0, 6.0, h - 5.0), (3.0, 3.0, 10.0), yaw_deg=-70.0),
    ]
    centers = np.array([[9.0, -2.0, h - 1.5], [-4.0, 0.0, -1.0]])  # the first rests on the ground
    radii = np.array([1.5, 1.0])
    origin = np.array([0.0, 0.0, 0.0])
    scan = lidar_scan(origin, centers, radii, P, statics=statics)
    full = lidar_scan(origin, centers, radii, P, statics=statics, windowed=False)
    np.testing.assert_array_equal(scan.points, full.points)
    np.testing.assert_array_equal(scan.hit_index, full.hit_index)
    codes = set(np.unique(scan.hit_index).tolist())
    assert codes == {0, 1, -2, -4, -5, -6, -7}
    pts, hi = scan.points, scan.hit_index
    rho = np.linalg.norm(pts - origin, axis=1)
    assert rho.max() <= P.range_m
    u = (pts - origin) / rho[:, None]
    cos_min = math.cos(math.radians(P.max_incidence_deg)) - 1e-9
    for j, s in enumerate(statics):
        code = static_hit_code(j, s)
        on = hi == code
        np.testing.assert_allclose(s.signed_distance(pts[on]), 0.0, atol=1e-9)
        t, n = s.intersect(origin, u)
        # Nothing of this static in front of any point.
        assert np.all(t >= rho - 1e-9)
        assert np.all(-np.einsum("ij,ij->i", u[on], n[on]) >= cos_min)
    for m in range(2):
        on = hi == m
        np.testing.assert_allclose(np.linalg.norm(pts[on] - centers[m], axis=1), radii[m],
                                   atol=1e-9)
        b = u @ (centers[m] - origin)
        disc = b * b - (np.sum((centers[m] - origin) ** 2) - radii[m] ** 2)
        t_near = b - np.sqrt(np.maximum(disc, 0.0))
        assert not np.any((disc > 0) & (b > 0) & (t_near < rho - 1e-9))
    # The sphere resting on the ground is seen; the ground is hidden under it.
    assert np.count_nonzero(hi == 0) > 300


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_windowed_equals_all_rays_random_scenes(seed):
    rng = np.random.default_rng(seed)
    h = rng.uniform(1.0, 12.0)
    statics = [GroundPlane(h, slope_deg=rng.choice([0.0, 3.0, 8.0]),
                           slope_azimuth_deg=rng.uniform(0, 360))]
    for _ in range(rng.integers(0, 4)):
        statics.append(Cylinder((rng.uniform(-15, 15), rng.uniform(-15, 15), h),
                                rng.uniform(0.1, 1.0), rng.uniform(1, 14)))
    for _ in range(rng.integers(0, 3)):
        statics.append(Box((rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(-5, h)),
                           tuple(rng.uniform(0.3, 8, 3)), rng.uniform(-180, 180)))
    m = rng.integers(0, 4)
    centers = rng.uniform(-14, 14, (m, 3))
    radii = rng.uniform(0.4, 3, m)
    origin = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 0)])
    a = lidar_scan(origin, centers, radii, COARSE, statics=statics)
    b = lidar_scan(origin, centers, radii, COARSE, statics=statics, windowed=False)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.hit_index, b.hit_index)


def test_statics_none_or_inactive_keep_sphere_scan_bit_for_bit():
    rng = np.random.default_rng(4)
    origin = np.array([1.0, -2.0, -3.0])
    centers = origin + rng.uniform(-12, 12, (4, 3))
    radii = rng.uniform(0.5, 2.5, 4)
    ref = lidar_scan(origin, centers, radii, P)
    for statics in (None, [], [Cylinder((100.0, 0.0, 0.0), 1.0, 1.0)], [GroundPlane(-5.0)],
                    [Box(tuple(origin), (1.0, 1.0, 1.0))]):  # far, above, containing the sensor
        s = lidar_scan(origin, centers, radii, P, statics=statics)
        np.testing.assert_array_equal(s.points, ref.points)
        np.testing.assert_array_equal(s.hit_index, ref.hit_index)
    # A static that hides nothing leaves the sphere points bit-identical.
    s = lidar_scan(origin, centers, radii, P, statics=[Cylinder(tuple(origin - [15, 0, -5]),
                                                                0.3, 2.0)])
    keep = s.hit_index >= 0
    assert np.count_nonzero(~keep) > 0
    np.testing.assert_array_equal(s.points[keep], ref.points)


def test_statics_noise_dropout_and_range_gate():
    statics = [GroundPlane(6.0), Cylinder((5.0, 0.0, 6.0), 0.3, 10.0)]
    par = LidarParams(range_noise_std_m=0.05, dropout_prob=0.1)
    origin = np.zeros(3)
    s1 = lidar_scan(origin, [[8.0, 5.0, 0.0]], [1.0], par, rng=np.random.default_rng(2),
                    statics=statics)
    s2 = lidar_scan(origin, [[8.0, 5.0, 0.0]], [1.0], par, rng=np.random.default_rng(2),
                    statics=statics)
    clean = lidar_scan(origin, [[8.0, 5.0, 0.0]], [1.0], P, statics=statics)
    np.testing.assert_array_equal(s1.points, s2.points)
    assert np.linalg.norm(s1.points, axis=1).max() <= P.range_m
    frac = s1.points.shape[0] / clean.points.shape[0]
    assert abs(frac - 0.9) < 0.01
    # Noise is along the ray: ground heights scatter by sigma * depression.
    g = s1.points[s1.hit_index == GROUND_HIT]
    dz = g[:, 2] - 6.0
    depression = g[:, 2] / np.linalg.norm(g, axis=1)
    assert abs(np.std(dz / depression) / 0.05 - 1.0) < 0.02
    with pytest.raises(ValueError):
        lidar_scan(origin, NONE3, NONE, par, statics=statics)


def test_sensor_below_ground_or_inside_static_ignores_it():
    origin = np.zeros(3)
    box = Box((0.0, 0.0, 0.0), (4.0, 4.0, 4.0))
    s = lidar_scan(origin, [[10.0, 0.0, 0.0]], [1.0], P, statics=[box, GroundPlane(-1.0)])
    ref = lidar_scan(origin, [[10.0, 0.0, 0.0]], [1.0], P)
    np.testing.assert_array_equal(s.points, ref.points)
    with pytest.raises(ValueError, match="statics must be"):
        lidar_scan(origin, NONE3, NONE, P, statics=[{"type": "box"}])


# ---------------------------------------------------------------- scenario tables


ISSUE_EXAMPLE = """
[world]
ground_z_m = 5.0              # flat ground, NED: 5 m below the start
[[static]]
type = "cylinder"             # a pole or a tree, standing on base
base = [15.0, 1.0, 5.0]       # NED, m
radius = 0.3
height = 12.0
[[static]]
type = "box"                  # a building or a wall
center = [25.0, -6.0, 0.0]
size = [4.0, 0.5, 10.0]       # m, along x, y, z before yaw
yaw_deg = 30.0
"""


def test_scenario_tables_of_the_issue():
    import tomllib

    from tubeavoid.world import ground_from_world, static_from_table

    data = tomllib.loads(ISSUE_EXAMPLE)
    g = ground_from_world(data["world"])
    assert g == GroundPlane(5.0)
    statics = [static_from_table(t, f"static[{j}].") for j, t in enumerate(data["static"])]
    assert statics == [Cylinder((15.0, 1.0, 5.0), 0.3, 12.0),
                       Box((25.0, -6.0, 0.0), (4.0, 0.5, 10.0), 30.0)]
    # The pole stands on the ground, the box's bottom face is the ground.
    assert statics[0].z_range == (-7.0, 5.0) and statics[1].z_range == (-5.0, 5.0)
    assert ground_from_world({}) is None
    assert ground_from_world({"ground_z_m": 3.0, "ground_slope_deg": 2.0,
                              "ground_slope_azimuth_deg": 90.0}) == GroundPlane(3.0, 2.0, 90.0)
    for table, msg in (
        ({"type": "cylinder", "base": [1, 2, 3], "radius": -1.0, "height": 2.0},
         r"static\[4\]\.radius: must be > 0"),
        ({"type": "cone"}, r"static\[4\]\.type: must be one of"),
        ({"type": "box", "center": [0, 0, 0]}, r"static\[4\]\.size: missing"),
        ({"type": "box", "center": [0, 0, 0], "size": [1, 1, 1], "radius": 2.0},
         r"static\[4\]\.radius: unknown key"),
        ({"type": "box", "center": [0, 0], "size": [1, 1, 1]}, r"static\[4\]\.center: must be"),
    ):
        with pytest.raises(ValueError, match=msg):
            static_from_table(table, "static[4].")
    with pytest.raises(ValueError, match=r"world\.ground_slope_deg: must be in \[0, 30\]"):
        ground_from_world({"ground_z_m": 5.0, "ground_slope_deg": 50.0})
    with pytest.raises(ValueError, match=r"world\.ground_slope_deg: needs world\.ground_z_m"):
        ground_from_world({"ground_slope_deg": 2.0})
