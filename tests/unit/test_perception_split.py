"""Splitting large clusters (poles, walls) into parts of bounded radius."""

import math

import numpy as np
import pytest

from tubeavoid.params import LidarParams
from tubeavoid.perception.split import part_geometry, part_radii, split_cluster, voxel_centroids
from tubeavoid.world import Box, Cylinder, GroundPlane, lidar_scan

P = LidarParams()
NONE3 = np.zeros((0, 3))
NONE = np.zeros(0)


def _check_partition(parts, n):
    allidx = np.concatenate(parts)
    assert allidx.size == n and np.array_equal(np.sort(allidx), np.arange(n))
    assert all(np.all(np.diff(p) > 0) for p in parts)


@pytest.mark.parametrize("r_max", [0.75, 1.5, 3.0])
def test_pole_and_wall_parts_within_bound(r_max):
    origin = np.zeros(3)
    pole = Cylinder((8.0, 2.0, 5.0), 0.3, 12.0)
    wall = Box((6.0, -6.0, 0.0), (12.0, 0.4, 10.0), yaw_deg=25.0)
    scan = lidar_scan(origin, NONE3, NONE, P, statics=[GroundPlane(5.0), pole, wall])
    for code in (-4, -5):  # statics[1] (the pole), statics[2] (the wall)
        pts = scan.points[scan.hit_index == code]
        parts = split_cluster(pts, r_max, min_points=3)
        _check_partition(parts, pts.shape[0])
        radii = part_radii(pts, parts)
        assert radii.max() <= r_max + 1e-12
        assert min(p.size for p in parts) >= 3
        # Not wastefully many: each part of an elongated cluster spans more
        # than the bound along the cut axis. Seen extent of the pole: its
        # whole height (12 m) within range; of the wall: about its width x height.
        if code == -4:
            assert math.ceil(12.0 / (2 * r_max)) <= len(parts) <= 2 * math.ceil(12.0 / (2 * r_max))
        else:
            assert len(parts) <= 4 * math.ceil(12.0 / (2 * r_max)) * math.ceil(10.0 / (2 * r_max))


def test_small_cluster_is_one_part_and_sparse_limit():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3))
    pts = 0.9 * pts / np.linalg.norm(pts, axis=1)[:, None]  # on a sphere of radius 0.9
    parts = split_cluster(pts, 1.0)
    assert len(parts) == 1 and np.array_equal(parts[0], np.arange(200))
    # Two points 10 m apart with min_points = 2 cannot be cut: one part.
    two = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    assert len(split_cluster(two, 1.0, min_points=2)) == 1
    parts = split_cluster(two, 1.0)
    assert len(parts) == 2 and part_radii(two, parts).max() == 0.0
    # Duplicates and a far point: terminates, bound holds.
    dup = np.vstack([np.zeros((50, 3)), [[5.0, 0, 0]]])
    parts = split_cluster(dup, 0.5)
    _check_partition(parts, 51)
    assert part_radii(dup, parts).max() <= 0.5
    assert split_cluster(np.zeros((0, 3)), 1.0) == []


def test_deterministic_and_validation():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-10, 10, (3000, 3))
    a, b = split_cluster(pts, 2.0, 3), split_cluster(pts, 2.0, 3)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    _check_partition(a, 3000)
    # Sparse points (0.4 per m^3): a part above the bound is one that could
    # not be cut into two of >= 3 points; with min_points = 1 none is.
    radii = part_radii(pts, a)
    sizes = np.array([x.size for x in a])
    assert sizes.min() >= 3 and np.all(sizes[radii > 2.0] < 6)
    assert part_radii(pts, split_cluster(pts, 2.0)).max() <= 2.0
    with pytest.raises(ValueError):
        split_cluster(pts, 0.0)
    with pytest.raises(ValueError):
        split_cluster(pts, 1.0, min_points=0)
    with pytest.raises(ValueError):
        split_cluster(pts[:, :2], 1.0)


def _numpy_split(p, max_radius_m, min_points):
    """The bisection as numpy computes it (BLAS covariance, LAPACK eigh): the
    reference of the compiled one."""
    done, todo = [], [np.arange(p.shape[0])]
    while todo:
        idx = todo.pop()
        d = p[idx] - p[idx].mean(axis=0)
        if idx.size < 2 * min_points or np.max(np.einsum("ij,ij->i", d, d)) <= max_radius_m**2:
            done.append(idx)
            continue
        s = d @ np.linalg.eigh(d.T @ d)[1][:, 2]
        left = s < 0.5 * (s.min() + s.max())
        k = int(np.count_nonzero(left))
        if k < min_points or idx.size - k < min_points:
            left = np.zeros(idx.size, dtype=bool)
            left[np.argsort(s, kind="stable")[: idx.size // 2]] = True
        todo += [idx[~left], idx[left]]
    return sorted(done, key=lambda a: int(a[0]))


def _numpy_voxels(points, voxel_m):
    cells = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    reps = np.column_stack([np.bincount(inverse, weights=points[:, k]) for k in range(3)])
    return reps / counts[:, None], inverse, counts


@pytest.mark.parametrize("seed", range(12))
def test_compiled_split_and_voxels_equal_numpy(seed):
    """The compiled bisection gives numpy's parts, and the compiled voxels
    numpy's centroids bit for bit, on walls, poles, blobs and sparse spreads
    (min_points 1-5: the median cut included)."""
    rng = np.random.default_rng(seed)
    kind = seed % 4
    n = int(rng.integers(5, 4000))
    if kind == 0:  # a wall: 20 x 6 m, 5 cm thick
        p = rng.uniform([0, 0, 0], [20, 0.05, 6], (n, 3))
    elif kind == 1:  # a pole
        p = rng.normal(0, [0.2, 0.2, 4.0], (n, 3))
    elif kind == 2:  # blobs
        p = rng.normal(0, 0.5, (n, 3)) + rng.uniform(-8, 8, (6, 3))[rng.integers(0, 6, n)]
    else:  # sparse: many cuts end at the median
        p = rng.uniform(-15, 15, (max(n // 50, 5), 3))
    p = p @ np.linalg.qr(rng.normal(size=(3, 3)))[0] + rng.uniform(-50, 50, 3)
    r_max = float(rng.uniform(0.5, 3.0))
    m = int(rng.integers(1, 6))
    got, want = split_cluster(p, r_max, m), _numpy_split(p, r_max, m)
    assert len(got) == len(want)
    assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
    v = float(rng.uniform(0.05, 0.5))
    for a, b in zip(voxel_centroids(p, v), _numpy_voxels(p, v), strict=True):
        assert np.array_equal(a, b)
    # The parts' centres, centroids and extents: numpy's means and norms.
    rows = np.concatenate(got)
    starts = np.concatenate([[0], np.cumsum([a.size for a in got])])
    centres, centroids, extents = part_geometry(p, rows, starts, p, rows, starts)
    for k, idx in enumerate(got):
        q = p[idx]
        d = q - q.mean(axis=0)
        assert np.array_equal(centres[k], q.mean(axis=0))
        assert np.array_equal(centroids[k], q.mean(axis=0))
        assert extents[k] == np.sqrt(np.max(np.einsum("ij,ij->i", d, d)))
        assert extents[k] <= r_max or idx.size < 2 * m


def test_median_cut_when_the_middle_leaves_too_few():
    """Nine points near the origin and one 10 m off: the cut through the
    middle of the extent leaves one point, fewer than min_points = 3, so the
    cut is at the median (five and five)."""
    rng = np.random.default_rng(1)
    p = np.vstack([rng.normal(0, 0.1, (9, 3)), [[10.0, 0.0, 0.0]]])
    parts = split_cluster(p, 1.0, 3)
    assert [len(a) for a in parts] == [5, 5]
    assert 9 in parts[0] or 9 in parts[1]
    assert all(np.array_equal(a, b) for a, b in zip(parts, _numpy_split(p, 1.0, 3), strict=True))


def test_voxels_of_a_cloud_beyond_the_int64_key_space():
    """Voxels of 1 cm over 200 km on every axis (a key space above 2**62):
    grouped by their cells in lexicographic (x, y, z) order, as numpy's
    ``unique`` of the cell rows, each centroid the mean of its points."""
    rng = np.random.default_rng(5)
    base = rng.uniform(-1e5, 1e5, (40, 3))
    p = np.vstack([base, base + 0.001, base[:7] + 0.5])  # pairs share a voxel
    v = 0.01
    reps, inverse, counts = voxel_centroids(p, v)
    cells = np.floor((p - p.min(axis=0)) / v).astype(np.int64)
    uniq, inv_np, cnt_np = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    assert float(np.prod(cells.max(axis=0) + 1.0)) > 2.0**62
    assert np.array_equal(inverse, inv_np.ravel()) and np.array_equal(counts, cnt_np)
    for j in range(reps.shape[0]):
        np.testing.assert_array_equal(reps[j], p[inverse == j].sum(axis=0) / counts[j])


def test_bad_inputs_raise_instead_of_hanging():
    """Non-finite points, an empty cloud and a voxel grid too fine for int64
    cell indices are errors, not hangs or out-of-bounds reads."""
    with pytest.raises(ValueError):
        split_cluster(np.array([[0.0, 0.0, np.nan], [1.0, 0.0, 0.0]]), 1.0)
    with pytest.raises(ValueError):
        voxel_centroids(np.zeros((0, 3)), 0.1)
    with pytest.raises(ValueError):
        voxel_centroids(np.array([[0.0, 0.0, 0.0], [1e6, 0.0, 0.0], [3.0, 0.0, 0.0]]), 1.5e-13)
    with pytest.raises(ValueError):
        voxel_centroids(np.array([[0.0, 0.0, np.inf]]), 0.1)
