"""Ground segmentation on simulated scans with known truth (``Scan.hit_index``):
accuracy with spheres resting on the ground, poles standing on it, slopes and
range noise; no ground where there is none; determinism and validation."""

import itertools
import math

import numpy as np
import pytest

from tubeavoid.params import GroundSegmentationParams, LidarParams, TrackingParams
from tubeavoid.perception import GroundSegmentation, perceive, segment_ground
from tubeavoid.world import GROUND_HIT, Box, Cylinder, GroundPlane, lidar_scan

P = LidarParams()
NONE3 = np.zeros((0, 3))
NONE = np.zeros(0)


def _scene(h, sigma, slope, trial):
    """Ground h below, optionally sloped; a sphere resting on it (touching),
    a pole standing on it and a sphere in the air, placed at random."""
    rng = np.random.default_rng(1000 + trial)
    g = GroundPlane(h, slope_deg=slope, slope_azimuth_deg=rng.uniform(0, 360))
    origin = np.array([0.0, 0.0, rng.uniform(-0.5, 0.0)])

    def on_ground(dist, az):
        x, y = dist * math.cos(az), dist * math.sin(az)
        return np.array([x, y, g.height_at(x, y)])

    az = rng.uniform(0, 2 * np.pi, 3)
    r_rest = rng.uniform(0.5, 2.0)
    c_rest = on_ground(rng.uniform(4, 12), az[0]) + r_rest * g.normal
    pole = Cylinder(tuple(on_ground(rng.uniform(4, 14), az[1])), rng.uniform(0.1, 0.4),
                    rng.uniform(4, 14))
    c_free = on_ground(rng.uniform(5, 12), az[2]) + [0, 0, -rng.uniform(2.5, h)]
    par = LidarParams(range_noise_std_m=sigma)
    scan = lidar_scan(origin, np.array([c_rest, c_free]), [r_rest, 1.0], par, statics=[g, pole],
                      rng=np.random.default_rng(trial) if sigma else None)
    # The resting sphere touches the ground.
    assert g.signed_distance(c_rest)[0] == pytest.approx(r_rest, abs=1e-12)
    return g, origin, scan


CASES = list(itertools.product((3.0, 5.0, 10.0), (0.0, 0.02), (0.0, 3.0), range(3)))


@pytest.mark.parametrize(("h", "sigma", "slope", "trial"), CASES)
def test_accuracy_with_obstacles_on_the_ground(h, sigma, slope, trial):
    g, origin, scan = _scene(h, sigma, slope, trial)
    seg = segment_ground(scan.points, sensor_origin=origin)
    hi = scan.hit_index
    ground = hi == GROUND_HIT
    assert seg.found and seg.mask.shape == ground.shape
    # The plane: normal within 0.02 deg, height within 1 mm.
    assert math.degrees(math.acos(min(1.0, float(seg.normal @ g.normal)))) < 0.02
    assert abs(seg.floor_z(1.0, -2.0) - g.height_at(1.0, -2.0)) < 1e-3
    assert seg.tilt_deg == pytest.approx(slope, abs=0.02)
    # Points misclassified as ground: at most 0.5 % of the non-ground points.
    n_obst = np.count_nonzero(~ground)
    assert np.count_nonzero(seg.mask & ~ground) <= 0.005 * n_obst
    # Each obstacle (the resting sphere, the free sphere, the pole) keeps 99 %.
    for code in (0, 1, -4):
        on = hi == code
        assert np.count_nonzero(on) > 100
        assert np.count_nonzero(seg.mask & on) <= 0.01 * np.count_nonzero(on)
    # A sphere resting on the ground shows no point within reach of the
    # ground threshold: nothing of it is lost.
    assert np.count_nonzero(seg.mask & (hi == 0)) == 0
    # Ground points left for clustering: a handful out of ~85,000 (noise tails).
    assert np.count_nonzero(~seg.mask & ground) <= (0 if sigma == 0.0 else 12)
    assert seg.n_ground == np.count_nonzero(seg.mask)
    assert seg.inlier_count >= 0.99 * np.count_nonzero(ground)


def test_exact_flat_ground_alone():
    for h in (3.0, 5.0, 10.0):
        origin = np.array([1.0, 2.0, -0.3])
        scan = lidar_scan(origin, NONE3, NONE, P, statics=[GroundPlane(h)])
        seg = segment_ground(scan.points, sensor_origin=origin)
        assert seg.found and seg.mask.all()
        np.testing.assert_allclose(seg.normal, [0, 0, -1], atol=1e-9)
        assert seg.offset_m == pytest.approx(h, abs=1e-9)
        np.testing.assert_allclose(seg.height_above(scan.points), 0.0, atol=1e-9)
        assert seg.height_above(origin) == pytest.approx(h + 0.3, abs=1e-9)
        # Without the sensor position: the height test alone, same result here.
        seg2 = segment_ground(scan.points)
        assert seg2.found and seg2.mask.all()


def test_clusters_after_ground_removal():
    """Ground points leave the clustering: what remains clusters into the
    obstacles only, none made of leftover ground points."""
    origin = np.zeros(3)
    scan = lidar_scan(origin, [[8.0, -3.0, 3.5], [6.0, 6.0, 1.0]], [1.5, 1.0],
                      LidarParams(range_noise_std_m=0.02),
                      statics=[GroundPlane(5.0), Cylinder((5.0, 2.0, 5.0), 0.3, 8.0)],
                      rng=np.random.default_rng(1))
    seg = segment_ground(scan.points, sensor_origin=origin)
    rest = ~seg.mask
    out = perceive(scan.points[rest], TrackingParams())
    code_of = {tuple(p): int(c) for p, c in zip(scan.points[rest], scan.hit_index[rest],
                                                  strict=True)}
    # Every cluster is one object, and each object is one cluster.
    truth = [{code_of[tuple(p)] for p in cl} for cl in out.clusters]
    assert out.n_clusters == 3 and all(len(t) == 1 for t in truth)
    assert sorted(next(iter(t)) for t in truth) == [-4, 0, 1]  # the pole is statics[1]


def test_no_ground_without_one():
    origin = np.zeros(3)
    # Spheres in the air.
    seg = segment_ground(lidar_scan(origin, [[8, 0, 2], [0, -6, 5], [-5, 5, -2]], [2, 1.5, 1],
                                    P).points, sensor_origin=origin)
    assert not seg.found and not seg.mask.any() and seg.normal is None and seg.inlier_count == 0
    assert seg.tilt_deg is None
    with pytest.raises(ValueError):
        seg.height_above(np.zeros(3))
    # A big sphere below: its top is level, but the rest of it lies below.
    for c, r in (([0, 0, 8.0], 5.0), ([3.0, 2.0, 12.0], 8.0)):
        pts = lidar_scan(origin, [c], [r], P).points
        assert pts.shape[0] > 40000
        assert not segment_ground(pts, sensor_origin=origin).found
    # A wall alone: far from level.
    pts = lidar_scan(origin, NONE3, NONE, P, statics=[Box((4.0, 0.0, 0.0), (0.5, 30, 10))]).points
    assert not segment_ground(pts, sensor_origin=origin).found
    # Too few points.
    assert not segment_ground(np.zeros((10, 3))).found
    assert segment_ground(np.zeros((0, 3))).mask.shape == (0,)


def test_ground_above_the_sensor_is_not_ground():
    # A level ceiling 3 m above: rejected when the sensor position is known.
    origin = np.zeros(3)
    pts = lidar_scan(origin, NONE3, NONE, P,
                     statics=[Box((0.0, 0.0, -4.0), (40.0, 40.0, 2.0))]).points
    assert pts.shape[0] > 10000
    assert not segment_ground(pts, sensor_origin=origin).found


def test_roof_below_is_not_the_ground():
    # A 10 x 10 m roof 3 m above the ground, straight below the vehicle,
    # returns more points near the nadir than the ground around it.
    h = 8.0
    origin = np.zeros(3)
    scan = lidar_scan(origin, NONE3, NONE, P,
                      statics=[GroundPlane(h), Box((0.0, 0.0, h - 1.5), (10.0, 10.0, 3.0), 20.0)])
    ground = scan.hit_index == GROUND_HIT
    assert np.count_nonzero(~ground) > 3 * np.count_nonzero(ground)
    seg = segment_ground(scan.points, sensor_origin=origin)
    assert seg.found and seg.offset_m == pytest.approx(h, abs=1e-6)
    np.testing.assert_array_equal(seg.mask, ground)


def test_walls_and_clutter():
    origin = np.zeros(3)
    h = 5.0
    scan = lidar_scan(origin, [[6.0, 3.0, h - 1.0]], [1.0], P,
                      statics=[GroundPlane(h), Box((4.0, 0.0, 0.0), (0.5, 30.0, 10.0)),
                               Box((-4.0, 0.0, 0.0), (0.5, 30.0, 10.0))])
    ground = scan.hit_index == GROUND_HIT
    assert np.count_nonzero(~ground) > np.count_nonzero(ground)  # walls dominate
    seg = segment_ground(scan.points, sensor_origin=origin)
    assert seg.found and abs(seg.offset_m - h) < 1e-3 and seg.tilt_deg < 0.02
    assert np.count_nonzero(seg.mask & ~ground) <= 0.005 * np.count_nonzero(~ground)
    assert not np.any(seg.mask & (scan.hit_index == 0))
    assert np.all(seg.mask[ground])
    # 1000 clutter points uniform in the field of regard: the plane holds,
    # and clutter below the ground (inside it) counts as ground.
    rng = np.random.default_rng(0)
    d = rng.normal(size=(1000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    clutter = d * (20.0 * rng.random(1000) ** (1 / 3))[:, None]
    seg = segment_ground(np.vstack([scan.points, clutter]), sensor_origin=origin)
    assert seg.found and abs(seg.offset_m - h) < 1e-3
    below = clutter[:, 2] > h
    np.testing.assert_array_equal(seg.mask[-1000:][below], True)
    assert np.count_nonzero(seg.mask[-1000:][~below]) <= 0.01 * np.count_nonzero(~below)


def test_deterministic_and_rng():
    _, origin, scan = _scene(5.0, 0.02, 3.0, 0)
    a = segment_ground(scan.points, sensor_origin=origin)
    b = segment_ground(scan.points, sensor_origin=origin)
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(a.normal, b.normal)
    assert a.offset_m == b.offset_m
    c = segment_ground(scan.points, sensor_origin=origin, rng=np.random.default_rng(99))
    d = segment_ground(scan.points, GroundSegmentationParams(seed=7), sensor_origin=origin)
    for other in (c, d):
        assert other.found
        assert math.degrees(math.acos(min(1.0, float(other.normal @ a.normal)))) < 0.01
        assert np.count_nonzero(other.mask != a.mask) <= 5
    assert isinstance(a, GroundSegmentation)


def test_params_validation():
    GroundSegmentationParams()
    for bad in ({"max_height_m": 0.0}, {"max_tilt_deg": 60.0}, {"min_points": 2},
                {"min_points": 5.5}, {"ransac_hypotheses": 0}, {"max_below_fraction": 1.5},
                {"fit_band_m": 0.05}, {"seed": -1}, {"refine_iterations": True},
                {"max_range_residual_m": float("nan")}):
        with pytest.raises(ValueError):
            GroundSegmentationParams(**bad)
    with pytest.raises(ValueError):
        segment_ground(np.zeros((100, 2)))
    with pytest.raises(ValueError):
        segment_ground(np.zeros((100, 3)), sensor_origin=[0.0, 1.0])


def test_compiled_passes_equal_their_numpy_formulas_bit_for_bit():
    from tubeavoid.perception.ground import _best_hypothesis, _centred_band, _ground_mask

    rng = np.random.default_rng(5)
    p = rng.uniform(-10.0, 10.0, (3000, 3))
    n = np.array([0.02, -0.01, -1.0])
    n /= np.linalg.norm(n)
    d, h_max, res = 4.0, 0.08, 0.08
    # Half the points on the tilted ground about 4 m below, 0.03 m noise.
    p[:1500, 2] = (d + n[0] * p[:1500, 0] + n[1] * p[:1500, 1]) / -n[2]
    p[:1500, 2] += rng.normal(0.0, 0.03, 1500)
    o = np.array([0.5, 0.2, -0.3])
    h = p[:, 0] * n[0]
    h += p[:, 1] * n[1]
    h += p[:, 2] * n[2]
    h += d
    h_o = float(o @ n + d)
    want = h <= h_max
    cand = np.flatnonzero(want & (h > 0.0))
    q = p[cand] - o
    rho = np.sqrt(np.einsum("ij,ij->i", q, q))
    want[cand] = rho * h[cand] <= res * (h_o - h[cand])
    mask, inl, below = _ground_mask(p, n, d, h_max, o, h_o, res)
    np.testing.assert_array_equal(mask, want)
    assert inl == np.count_nonzero(np.abs(h) <= h_max) and inl >= 1000
    assert below == np.count_nonzero(h < -h_max)
    mask0, _, _ = _ground_mask(p, n, d, h_max, np.zeros(0), 0.0, res)
    np.testing.assert_array_equal(mask0, h <= h_max)
    cols = np.ascontiguousarray(p[np.abs(h) <= 0.25].T)  # as the band was gathered
    assert cols.shape[1] >= 500
    q, c = _centred_band(np.ascontiguousarray(p.T), n, d, 0.25)
    np.testing.assert_array_equal(c, cols.mean(axis=1))
    np.testing.assert_array_equal(q, cols - cols.mean(axis=1)[:, None])
    normals = np.vstack([n, [0.0, 0.0, -1.0], [0.1, 0.0, -0.995]])
    offsets = np.array([d, 2.0, 4.0])
    hk = p @ normals.T + offsets
    score = np.count_nonzero(np.abs(hk) <= 0.25, axis=0)
    score = score - 4.0 * np.count_nonzero(hk < -0.25, axis=0)
    assert _best_hypothesis(p, normals, offsets, 0.25, 4.0) == int(np.argmax(score)) == 0


def test_step1_and_refinement_kernels_equal_numpy_bit_for_bit():
    from tubeavoid.perception.ground import (
        _gather_rows_t,
        _height_seeds,
        _hypotheses,
    )

    rng = np.random.default_rng(11)
    s = rng.uniform(-20.0, 20.0, (1024, 3))
    s[:900, 2] = 3.0 + rng.normal(0.0, 0.02, 900)  # a flat ground 3 m below
    tri = s[rng.integers(0, s.shape[0], (64, 3))]
    tri[5, 2] = tri[5, 0]  # a degenerate triplet (zero normal): dropped
    cos_tilt = math.cos(math.radians(12.0))
    seeds = np.array([2.9, 3.1])
    normals, offsets = _hypotheses(tri, cos_tilt, seeds)
    # The numpy formulation of step 1.
    nn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.sqrt(np.einsum("ij,ij->i", nn, nn))
    ok = norm > 1e-9
    nn = nn[ok] / norm[ok, None]
    nn *= np.where(nn[:, 2] > 0.0, -1.0, 1.0)[:, None]
    keep = -nn[:, 2] >= cos_tilt
    want_off = -np.einsum("ij,ij->i", nn[keep], tri[ok][keep, 0])
    want_n = np.vstack([nn[keep], np.tile([0.0, 0.0, -1.0], (2, 1))])
    assert not ok[5] and 10 <= int(keep.sum()) < 63
    np.testing.assert_array_equal(normals, want_n)
    np.testing.assert_array_equal(offsets, np.concatenate([want_off, seeds]))
    # Histogram seeds: numpy.histogram's bins over the same edges.
    z = s[:, 2]
    edges = np.arange(z.min(), z.max() + 1.0, 0.5)
    counts, _ = np.histogram(z, bins=edges)
    densest = int(np.argmax(counts))
    lowest = int(np.flatnonzero(counts >= 0.1 * counts[densest])[-1])
    want = 0.5 * (edges[[densest, lowest]] + edges[[densest + 1, lowest + 1]])
    np.testing.assert_array_equal(_height_seeds(z, edges), want)
    assert abs(want[0] - 3.0) <= 0.5  # the densest bin holds the ground
    idx = rng.integers(0, s.shape[0], 500)
    np.testing.assert_array_equal(_gather_rows_t(s, idx), s[idx].T)
