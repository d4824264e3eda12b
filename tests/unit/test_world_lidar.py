"""Simulated LiDAR: geometry, occlusion, range gate, noise, windows, detection."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.params import LidarParams
from tubeavoid.world import ObstacleMotion, lidar_scan, ray_directions, ray_grid

P = LidarParams()
COARSE = LidarParams(azimuth_resolution_deg=2.0, elevation_resolution_deg=2.0)


def _direction(az_deg, el_deg):
    a, e = math.radians(az_deg), math.radians(el_deg)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])


def _same_scan(s1, s2):
    return (
        s1.points.shape == s2.points.shape
        and np.array_equal(s1.points, s2.points)
        and np.array_equal(s1.hit_index, s2.hit_index)
    )


sphere_sets = st.lists(
    st.tuples(
        st.floats(0.0, 360.0),  # azimuth, deg
        st.floats(-90.0, 90.0),  # elevation, deg
        st.floats(2.0, 24.0),  # centre distance, m
        st.floats(0.3, 3.0),  # radius, m
    ),
    min_size=1,
    max_size=4,
)


def _spheres(spec, origin):
    centers, radii = [], []
    for az, el, dist, r in spec:
        if dist <= r + 0.05:
            dist = r + 0.05 + dist  # keep the sensor outside
        centers.append(origin + dist * _direction(az, el))
        radii.append(r)
    return np.array(centers), np.array(radii)


@settings(max_examples=40, deadline=None)
@given(spec=sphere_sets, ox=st.floats(-50, 50), oz=st.floats(-50, 50))
def test_points_on_facing_surfaces_within_range(spec, ox, oz):
    origin = np.array([ox, 1.5, oz])
    centers, radii = _spheres(spec, origin)
    scan = lidar_scan(origin, centers, radii, P, time_s=1.25)
    assert scan.time_s == 1.25
    np.testing.assert_array_equal(scan.origin, origin)
    assert scan.points.shape == (scan.hit_index.size, 3)
    if scan.points.size == 0:
        return
    c = centers[scan.hit_index]
    r = radii[scan.hit_index]
    # On the surface of the sphere it is attributed to.
    np.testing.assert_allclose(np.linalg.norm(scan.points - c, axis=1), r, rtol=0, atol=1e-9)
    # On the side facing the sensor.
    assert np.all(np.einsum("ij,ij->i", scan.points - c, origin - c) > 0.0)
    # Inside the field of regard.
    assert np.all(np.linalg.norm(scan.points - origin, axis=1) <= P.range_m + 1e-12)
    # Nothing is in front of the returned point along its ray (nearest hit).
    d = scan.points - origin
    rng_pt = np.linalg.norm(d, axis=1)
    u = d / rng_pt[:, None]
    for m in range(len(radii)):
        b = u @ (centers[m] - origin)
        disc = b * b - (np.sum((centers[m] - origin) ** 2) - radii[m] ** 2)
        t_near = b - np.sqrt(np.maximum(disc, 0.0))
        blocked = (disc > 0) & (b > 0) & (t_near < rng_pt - 1e-9)
        assert not np.any(blocked)


def test_hidden_sphere_returns_nothing():
    origin = np.zeros(3)
    front = np.array([[8.0, 0.0, 0.0]])
    behind = np.array([[16.0, 0.2, -0.1]])
    # Control: alone, the far sphere is seen.
    alone = lidar_scan(origin, behind, [1.5], P)
    assert alone.points.shape[0] > 100
    scan = lidar_scan(origin, np.vstack([front, behind]), [2.0, 1.5], P)
    assert scan.points.shape[0] > 100
    assert np.all(scan.hit_index == 0)
    # Partly hidden: only the part outside the occluder's disc is seen.
    part = lidar_scan(origin, np.array([[8.0, 0, 0], [16.0, 3.0, 0]]), [2.0, 1.5], P)
    n_part = np.count_nonzero(part.hit_index == 1)
    n_alone = lidar_scan(origin, [[16.0, 3.0, 0]], [1.5], P).points.shape[0]
    assert 0 < n_part < n_alone


def test_range_gate():
    origin = np.array([3.0, -2.0, 1.0])
    # Straddles the range sphere: only its part nearer than 20 m returns.
    centers = origin + np.array([[20.5, 0.0, 0.0], [0.0, 0.0, 19.0]])
    scan = lidar_scan(origin, centers, [2.0, 3.0], P)
    dist = np.linalg.norm(scan.points - origin, axis=1)
    assert scan.points.shape[0] > 0 and set(np.unique(scan.hit_index)) == {0, 1}
    assert dist.max() <= 20.0
    # With range noise the gate applies to the measured range.
    noisy = LidarParams(range_noise_std_m=0.3)
    scan_n = lidar_scan(origin, centers, [2.0, 3.0], noisy, rng=np.random.default_rng(3))
    assert np.linalg.norm(scan_n.points - origin, axis=1).max() <= 20.0
    # Wholly beyond range: nothing.
    far = lidar_scan(origin, origin + np.array([[0.0, 22.05, 0.0]]), [2.0], P)
    assert far.points.shape == (0, 3) and far.hit_index.shape == (0,)


def test_sensor_inside_sphere_ignores_it():
    origin = np.zeros(3)
    centers = np.array([[0.5, 0.0, 0.0], [10.0, 0.0, 0.0]])
    scan = lidar_scan(origin, centers, [2.0, 1.0], P)
    assert scan.points.shape[0] > 0
    assert np.all(scan.hit_index == 1)
    np.testing.assert_array_equal(scan.points, lidar_scan(origin, centers[1:], [1.0], P).points)


def test_incidence_cutoff():
    origin = np.zeros(3)
    center = np.array([[10.0, 2.0, -1.0]])
    for inc in (45.0, 60.0, 90.0):
        par = LidarParams(max_incidence_deg=inc)
        scan = lidar_scan(origin, center, [3.0], par)
        n = (scan.points - center) / 3.0
        u = scan.points / np.linalg.norm(scan.points, axis=1)[:, None]
        inc_deg = np.degrees(np.arccos(np.clip(-np.einsum("ij,ij->i", u, n), -1, 1)))
        assert inc_deg.max() <= inc + 1e-6
        # The cut is near the limit, not far inside it.
        assert inc_deg.max() >= inc - 3.0


def test_seeded_noise_and_dropout_repeat():
    par = LidarParams(range_noise_std_m=0.05, dropout_prob=0.2)
    origin = np.array([1.0, 2.0, -3.0])
    centers = origin + np.array([[8.0, 1.0, 0.0], [0.0, -12.0, 4.0]])
    radii = [1.5, 2.5]
    s1 = lidar_scan(origin, centers, radii, par, rng=np.random.default_rng(7))
    s2 = lidar_scan(origin, centers, radii, par, rng=np.random.default_rng(7))
    s3 = lidar_scan(origin, centers, radii, par, rng=np.random.default_rng(8))
    assert s1.points.shape[0] > 100
    assert _same_scan(s1, s2)
    assert not _same_scan(s1, s3)
    with pytest.raises(ValueError):
        lidar_scan(origin, centers, radii, par)
    with pytest.raises(ValueError):
        lidar_scan(origin, centers, radii, LidarParams(dropout_prob=0.1))


def test_noise_statistics():
    sigma = 0.04
    origin = np.zeros(3)
    centers = np.array([[6.0, 0.0, 0.0], [0.0, -7.0, 3.0], [-5.0, 4.0, 5.0]])
    radii = [2.5, 2.5, 2.0]
    clean = lidar_scan(origin, centers, radii, P)
    noisy = lidar_scan(
        origin, centers, radii, LidarParams(range_noise_std_m=sigma), rng=np.random.default_rng(11)
    )
    # Spheres well inside range: no point gated, same rays in the same order.
    assert noisy.points.shape == clean.points.shape and clean.points.shape[0] > 10000
    np.testing.assert_array_equal(noisy.hit_index, clean.hit_index)
    err = np.linalg.norm(noisy.points, axis=1) - np.linalg.norm(clean.points, axis=1)
    assert abs(err.std() / sigma - 1.0) < 0.03
    assert abs(err.mean()) < 4 * sigma / math.sqrt(err.size)
    # The error is along the ray: directions unchanged.
    u_c = clean.points / np.linalg.norm(clean.points, axis=1)[:, None]
    u_n = noisy.points / np.linalg.norm(noisy.points, axis=1)[:, None]
    np.testing.assert_allclose(u_n, u_c, atol=1e-12)


def test_dropout_fraction():
    p_drop = 0.3
    origin = np.zeros(3)
    centers = np.array([[6.0, 0.0, 0.0], [0.0, -7.0, 3.0]])
    radii = [2.5, 2.5]
    clean = lidar_scan(origin, centers, radii, P)
    kept = lidar_scan(
        origin, centers, radii, LidarParams(dropout_prob=p_drop), rng=np.random.default_rng(5)
    )
    n = clean.points.shape[0]
    frac = 1.0 - kept.points.shape[0] / n
    assert abs(frac - p_drop) < 4 * math.sqrt(p_drop * (1 - p_drop) / n)
    # Survivors are exact clean points.
    clean_set = {tuple(p) for p in clean.points}
    assert all(tuple(p) in clean_set for p in kept.points)


WINDOW_CASES = {
    "straight below (pole)": ([0, 0, 0], [[0.0, 0.0, 9.0]], [2.0]),
    "straight above (pole)": ([0, 0, 0], [[0.0, 0.0, -15.0]], [1.0]),
    "near pole, off axis": ([0, 0, 0], [[1.5, -0.7, 12.0]], [2.5]),
    "straddles azimuth 0/360": ([0, 0, 0], [[12.0, 0.3, 1.0]], [1.5]),
    "straddles azimuth, high": ([2, 3, 4], [[2.5, 3.05, -6.0]], [3.0]),
    "beyond range, partial": ([0, 0, 0], [[-21.0, 3.0, 2.0]], [2.5]),
    "big and near": ([0, 0, 0], [[2.0, 2.2, 0.5]], [2.9]),
    "overlap and occlusion": (
        [0, 0, 0],
        [[10.0, 0.0, 0.0], [15.0, 1.0, -0.5], [14.0, -0.2, 0.8], [0.2, 0.0, 11.0]],
        [2.0, 3.0, 1.0, 3.0],
    ),
}


@pytest.mark.parametrize("name", list(WINDOW_CASES))
@pytest.mark.parametrize("par", [P, COARSE, LidarParams(max_incidence_deg=90.0)], ids=str)
def test_windowed_equals_all_rays(name, par):
    origin, centers, radii = WINDOW_CASES[name]
    fast = lidar_scan(origin, centers, radii, par)
    full = lidar_scan(origin, centers, radii, par, windowed=False)
    assert full.points.shape[0] > 0
    assert _same_scan(fast, full)


@settings(max_examples=30, deadline=None)
@given(spec=sphere_sets)
def test_windowed_equals_all_rays_random(spec):
    origin = np.array([0.0, 0.0, 0.0])
    centers, radii = _spheres(spec, origin)
    for par in (COARSE, LidarParams(azimuth_resolution_deg=1.5, elevation_resolution_deg=1.0)):
        assert _same_scan(
            lidar_scan(origin, centers, radii, par),
            lidar_scan(origin, centers, radii, par, windowed=False),
        )


def test_ray_grid():
    az, el = ray_grid(P)
    assert az.size == 720 and el.size == 361
    assert az[0] == 0.0 and az[-1] < 2 * math.pi
    assert el[0] == -math.pi / 2 and el[-1] == pytest.approx(math.pi / 2)
    dirs, ids = ray_directions(COARSE)
    # 2 deg: 180 azimuths x 89 inner rows + one ray at each pole.
    assert dirs.shape == (180 * 89 + 2, 3) and np.all(np.diff(ids) > 0)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-15)
    np.testing.assert_array_equal(dirs[0], [0.0, 0.0, 1.0])  # straight down
    np.testing.assert_array_equal(dirs[-1], [0.0, 0.0, -1.0])  # straight up


@pytest.mark.parametrize("radius", [1.0, 2.9])
def test_surface_just_inside_range_is_seen(radius):
    # Head-on approach: surface 0.05 m inside range must return, whatever the
    # direction relative to the ray grid; 0.05 m outside it must not.
    rng = np.random.default_rng(2)
    origin = np.zeros(3)
    for _ in range(60):
        u = _direction(rng.uniform(0, 360), math.degrees(math.asin(rng.uniform(-1, 1))))
        inside = lidar_scan(origin, [(P.range_m - 0.05 + radius) * u], [radius], P)
        outside = lidar_scan(origin, [(P.range_m + 0.05 + radius) * u], [radius], P)
        assert inside.points.shape[0] >= 1
        assert outside.points.shape[0] == 0


def _vehicle(t, cruise=3.4, accel=3.5):
    t1 = cruise / accel
    x = 0.5 * accel * t * t if t < t1 else 0.5 * accel * t1 * t1 + cruise * (t - t1)
    return np.array([x, 0.0, 0.0])


def test_paper_sim1_detection_time():
    # Straight flight along +x (3.5 m/s^2 to a 3.4 m/s cruise) past the paper's
    # Sim I obstacle; the paper detects it at 3.35 s.
    ob = ObstacleMotion(2.9, [23.5, 7.1, 38.4], [-2.6, -3.8, -3.2], [0.7, 0.9, -1.2])
    ts = np.arange(0, 6.0, 1e-4)
    gap = np.array([np.linalg.norm(ob.position_at(t) - _vehicle(t)) for t in ts]) - 2.9
    t_in = ts[np.argmax(gap <= P.range_m)]
    assert 3.30 < t_in < 3.40
    t_first = None
    for k in range(120):
        t = 0.05 * k
        if lidar_scan(_vehicle(t), [ob.position_at(t)], [2.9], P, time_s=t).points.size:
            t_first = t
            break
    assert t_first is not None
    # The first scan after the surface enters range already sees it.
    assert t_in <= t_first + 1e-9 < t_in + 0.05 + 1e-9
    assert 3.35 - 1e-9 <= t_first <= 3.45


def test_bad_inputs():
    with pytest.raises(ValueError):
        lidar_scan([0, 0], [[5, 0, 0]], [1.0], P)
    with pytest.raises(ValueError):
        lidar_scan([0, 0, 0], [[5, 0, 0]], [1.0, 2.0], P)
    with pytest.raises(ValueError):
        lidar_scan([0, 0, 0], [[5, 0, 0]], [0.0], P)
    with pytest.raises(ValueError):
        lidar_scan([0, 0, 0], [[5, 0, 0]], [1.0], LidarParams(max_incidence_deg=0.0))
    empty = lidar_scan([0, 0, 0], np.zeros((0, 3)), [], P)
    assert empty.points.shape == (0, 3) and empty.hit_index.dtype.kind == "i"


def _cast_numpy(rows, cols, grid, rel, c2, rad, range_m, cos_inc_min):
    """The block cast in numpy (the formulation the compiled pass replaced):
    nearest near root per ray, kept if it returns; (ids, t, m, dirs)."""
    _, _, cos_az, sin_az, cos_el, sin_el = grid
    n_az, n_el = cos_az.size, cos_el.size
    ce = cos_el[rows][:, None]
    dx, dy = ce * cos_az[cols][None, :], ce * sin_az[cols][None, :]
    dz = np.broadcast_to(-sin_el[rows][:, None], dx.shape)
    best_t = np.full(dx.shape, np.inf)
    best_m = np.zeros(dx.shape, dtype=np.int64)
    best_r = np.zeros(dx.shape, dtype=bool)
    for m in range(rel.shape[0]):
        b = dx * rel[m, 0]
        b += dy * rel[m, 1]
        b += dz * rel[m, 2]
        disc = b * b - c2[m]
        hit = (disc >= 0.0) & (b > 0.0)
        sq = np.sqrt(np.where(hit, disc, 0.0))
        t = np.where(hit, c2[m] / np.where(hit, b + sq, 1.0), np.inf)
        better = t < best_t
        best_t[better], best_m[better] = t[better], m
        best_r[better] = (sq >= cos_inc_min * rad[m])[better]
    best_r &= best_t <= range_m
    pole = (rows == 0) | (rows == n_el - 1)
    best_r[pole, :] &= cols[None, :] == 0
    ii, jj = np.nonzero(best_r)
    dirs = np.column_stack([dx[ii, jj], dy[ii, jj], dz[ii, jj]])
    return rows[ii] * n_az + cols[jj], best_t[ii, jj], best_m[ii, jj], dirs


@pytest.mark.parametrize("seed", range(6))
def test_compiled_block_cast_equals_the_numpy_formulation(seed):
    from tubeavoid.world.lidar import _cast, _grid

    rng = np.random.default_rng(seed)
    par = LidarParams()
    grid = _grid(float(par.azimuth_resolution_deg), float(par.elevation_resolution_deg))
    n_az, n_el = grid[2].size, grid[4].size
    m = int(rng.integers(1, 6))
    rel = rng.normal(size=(m, 3)) * 8.0
    rad = rng.uniform(0.5, 3.0, m)
    rel *= np.maximum(1.0, (rad + 0.5) / np.linalg.norm(rel, axis=1))[:, None]  # outside
    c2 = (rel * rel).sum(axis=1) - rad * rad
    # A block around the first sphere's direction (seed 0: from the pole row).
    d0 = np.linalg.norm(rel[0])
    row0 = int((math.asin(-rel[0, 2] / d0) + 0.5 * math.pi) / (math.pi / (n_el - 1)))
    col0 = int(math.atan2(rel[0, 1], rel[0, 0]) / (2.0 * math.pi / n_az))
    lo = 0 if seed == 0 else min(max(row0 - 20, 0), n_el - 40)
    rows = np.arange(lo, lo + 40)
    cols = np.unique(np.concatenate([np.arange(col0 - 100, col0 + 100) % n_az,
                                     rng.choice(n_az, size=50, replace=False)]))  # fmt: skip
    cos_inc = math.cos(math.radians(par.max_incidence_deg))
    got = _cast(rows, cols, grid, rel, c2, rad, par.range_m, cos_inc, True)
    want = _cast_numpy(rows, cols, grid, rel, c2, rad, par.range_m, cos_inc)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
    assert got[1].size > 0
