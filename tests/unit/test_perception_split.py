"""Splitting large clusters (poles, walls) into parts of bounded radius."""

import math

import numpy as np
import pytest

from tubeavoid.params import LidarParams
from tubeavoid.perception.split import part_radii, split_cluster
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
