"""The scene stage (``perceive_scene``): ground points leave the clustering,
structure is cut into static parts of bounded radius, sphere obstacles stay
sphere clusters; and the floor constraint of guidance."""

import math

import numpy as np
import pytest

from tubeavoid.avoider import STATIC_ID_BASE, Avoider
from tubeavoid.guidance.floor import floor_height, floor_setpoint
from tubeavoid.params import (
    AllParams,
    GroundSegmentationParams,
    LidarParams,
    StructureParams,
    TrackingParams,
)
from tubeavoid.perception.pipeline import perceive, perceive_scene
from tubeavoid.world import GROUND_HIT, Box, Cylinder, GroundPlane, lidar_scan

TP = TrackingParams()
NOISY = LidarParams(range_noise_std_m=0.02)


def _same(a, b):
    assert len(a.spheres) == len(b.spheres)
    for s, t in zip(a.spheres, b.spheres, strict=True):
        np.testing.assert_array_equal(s.center, t.center)
        assert s.radius == t.radius and s.method == t.method
    for c, d in zip(a.clusters, b.clusters, strict=True):
        np.testing.assert_array_equal(c, d)


def _street(h, slope, sigma, seed):
    """Ground h below (sloped), a sphere resting on it, a sphere in the air,
    a pole and a wall standing on it."""
    g = GroundPlane(h, slope_deg=slope, slope_azimuth_deg=40.0)

    def on_ground(x, y):
        return np.array([x, y, g.height_at(x, y)])

    c_rest = on_ground(8.0, 4.0) + 1.2 * g.normal
    c_air = np.array([10.0, -3.0, -1.5])
    pole = Cylinder(tuple(on_ground(6.0, -5.0)), 0.3, 10.0)
    wb = on_ground(-9.0, 2.0)
    wall = Box((wb[0], wb[1], wb[2] - 3.0), (0.4, 8.0, 8.0), yaw_deg=15.0)
    par = NOISY if sigma else LidarParams()
    origin = np.zeros(3)
    scan = lidar_scan(origin, [c_rest, c_air], [1.2, 1.0], par, statics=[g, pole, wall],
                      rng=np.random.default_rng(seed) if sigma else None)
    return g, origin, scan


@pytest.mark.parametrize(("h", "slope", "sigma"), [(3.0, 0.0, 0.0), (5.0, 3.0, 0.02),
                                                   (10.0, 4.0, 0.02)])
def test_scene_split_into_ground_static_parts_and_spheres(h, slope, sigma):
    g, origin, scan = _street(h, slope, sigma, seed=3)
    out = perceive_scene(scan.points, TP, origin)
    hi = scan.hit_index
    ground = hi == GROUND_HIT
    seg = out.ground
    assert out.floor_found and seg.tilt_deg == pytest.approx(slope, abs=0.05)
    # Misclassified as ground: <= 0.5 % of the non-ground points; each
    # obstacle keeps 99 % of its points, the resting sphere all of them.
    assert np.count_nonzero(seg.mask & ~ground) <= 0.005 * np.count_nonzero(~ground)
    for code in (0, 1, -4, -5):
        on = hi == code
        assert np.count_nonzero(on) > 100
        assert np.count_nonzero(seg.mask & on) <= 0.01 * np.count_nonzero(on)
    assert np.count_nonzero(seg.mask & (hi == 0)) == 0
    # The two spheres are sphere clusters (fits), the pole and the wall static parts.
    assert out.moving.n_clusters == 2
    assert all(s.method == "fit" for s in out.moving.spheres)
    fitted = sorted(s.fit_radius for s in out.moving.spheres)
    assert fitted == pytest.approx([1.0, 1.2], abs=0.02)
    rest = scan.points[~seg.mask]
    code = {tuple(p): int(c) for p, c in zip(rest, hi[~seg.mask], strict=True)}
    owners = [{code[tuple(p)] for p in part} for part in out.static.clusters]
    assert {next(iter(o)) for o in owners} == {-4, -5} and all(len(o) == 1 for o in owners)
    n_pole = sum(1 for o in owners if o == {-4})
    assert n_pole >= 3  # a 10 m pole is a column of parts, not one sphere
    lim = StructureParams().max_part_radius_m
    for sph, part in zip(out.static.spheres, out.static.clusters, strict=True):
        d = np.linalg.norm(part - sph.center, axis=1)
        assert d.max() <= lim + 1e-9
        assert sph.radius == pytest.approx(d.max() + TP.safety_margin_m)
    # Every non-ground point of the pole and the wall is in exactly one part.
    n_parts = sum(p.shape[0] for p in out.static.clusters)
    assert n_parts == np.count_nonzero(~seg.mask & ((hi == -4) | (hi == -5)))


def test_scene_without_ground_or_structure_is_perceive():
    origin = np.zeros(3)
    scan = lidar_scan(origin, [[8, 0, 2], [0, -6, 5], [-5, 5, -2]], [2, 1.5, 1], NOISY,
                      rng=np.random.default_rng(0))
    ref = perceive(scan.points, TP, origin)
    out = perceive_scene(scan.points, TP, origin)
    assert not out.floor_found and out.static.n_clusters == 0
    _same(out.moving, ref)
    off = perceive_scene(scan.points, TP, origin, GroundSegmentationParams(enabled=False))
    assert off.ground is None
    _same(off.moving, ref)


def test_merged_spheres_in_the_air_are_not_structure():
    """Two overlapping spheres: one cloud, no sphere fit, 3 m wide, but thick
    and off the ground: the tracker's (it splits it by its tracks)."""
    origin = np.zeros(3)
    scan = lidar_scan(origin, [[9.0, -1.2, 0.0], [9.0, 1.2, 0.0]], [1.5, 1.5], LidarParams())
    out = perceive_scene(scan.points, TP, origin)
    assert out.moving.n_clusters == 1 and out.static.n_clusters == 0
    assert out.moving.spheres[0].method != "fit" and out.moving.spheres[0].extent_m > 1.5


def test_structure_off_and_ground_off():
    g, origin, scan = _street(5.0, 0.0, 0.0, 0)
    out = perceive_scene(scan.points, TP, origin, structure=StructureParams(enabled=False))
    assert out.static.n_clusters == 0 and out.moving.n_clusters == 4
    off = perceive_scene(scan.points, TP, origin, GroundSegmentationParams(enabled=False))
    assert off.ground is None
    # The ground then stays in the clustering: one cloud with the pole and the
    # wall standing on it, neither thin nor on a fitted ground, bounded by one
    # sphere of more than 12 m (the paper's pipeline, which issue 17 measured
    # paralysing the tube).
    n_ground = np.count_nonzero(scan.hit_index == GROUND_HIT)
    big = max(off.moving.spheres, key=lambda s: s.n_points)
    assert big.n_points > n_ground and big.extent_m > 12.0 and off.static.n_clusters == 0


def test_floor_setpoint_projection():
    n = GroundPlane(5.0).normal
    d = GroundPlane(5.0).offset_m
    above = np.array([3.0, 1.0, 2.5])  # 2.5 m above the ground
    assert floor_setpoint(above, n, d, 2.0) is above
    low = np.array([3.0, 1.0, 4.0])  # 1 m above
    lifted = floor_setpoint(low, n, d, 2.0)
    np.testing.assert_allclose(lifted, [3.0, 1.0, 3.0])
    # A slope: moved along the normal onto the plane at the margin.
    g = GroundPlane(5.0, slope_deg=5.0, slope_azimuth_deg=30.0)
    p = np.array([10.0, -4.0, g.height_at(10.0, -4.0) + 1.0])  # 1 m below the surface
    q = floor_setpoint(p, g.normal, g.offset_m, 2.0)
    assert floor_height(q, g.normal, g.offset_m) == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(np.cross(q - p, g.normal), 0.0, atol=1e-12)
    # The straight path from a vehicle above the floor stays above it.
    uav = np.array([0.0, 0.0, 0.0])
    s = np.linspace(0.0, 1.0, 101)[:, None]
    path = uav + s * (q - uav)
    assert (path @ g.normal + g.offset_m >= 2.0 - 1e-12).all()


def test_avoider_floor_and_static_estimates():
    origin = np.zeros(3)
    pole = Cylinder((8.0, 0.0, 5.0), 0.3, 10.0)
    scan = lidar_scan(origin, np.zeros((0, 3)), np.zeros(0), LidarParams(),
                      statics=[GroundPlane(5.0), pole])
    av = Avoider(AllParams(), "tube")
    goal_low = np.array([30.0, 0.0, 4.0])  # 1 m above the ground: below the floor
    out = av.step(0.0, scan.points, origin, np.zeros(3), goal_low)
    assert out.ground.found and out.floor_applied
    # Lifted onto 2 m above the fitted ground (within 1 mm of the true one at 30 m).
    assert out.ground.height_above(out.setpoint) == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(out.setpoint, [30.0, 0.0, 3.0], atol=1e-3)
    assert out.ground.floor_z(30.0, 0.0) == pytest.approx(5.0, abs=1e-3)
    # The pole: static parts given to guidance at once (no convergence
    # period), at rest, ids from STATIC_ID_BASE.
    assert out.static.n_clusters >= 3 and len(out.estimates) == out.static.n_clusters
    assert out.track_ids == tuple(STATIC_ID_BASE + k for k in range(out.static.n_clusters))
    for e in out.estimates:
        assert not e.velocity.any() and not e.acceleration.any()
        assert math.hypot(e.position[0] - 8.0, e.position[1]) < 0.5
    # A lost scan keeps the floor and the parts; "none" ignores the floor.
    out2 = av.step(0.05, None, origin, np.zeros(3), goal_low)
    assert out2.floor_applied and len(out2.estimates) == len(out.estimates)
    none = Avoider(AllParams(), "none").step(0.0, scan.points, origin, np.zeros(3), goal_low)
    assert not none.floor_applied and none.setpoint == pytest.approx(goal_low)
    # Ground segmentation off: no floor.
    params = AllParams(ground=GroundSegmentationParams(enabled=False))
    off = Avoider(params, "tube").step(0.0, scan.points, origin, np.zeros(3), goal_low)
    assert off.ground is None and not off.floor_applied


def test_params_validation():
    with pytest.raises(ValueError, match="floor_margin_m"):
        GroundSegmentationParams(floor_margin_m=-1.0)
    with pytest.raises(ValueError, match="enabled"):
        GroundSegmentationParams(enabled=1)
    with pytest.raises(ValueError, match="max_part_radius_m"):
        StructureParams(max_part_radius_m=0.0)
    assert AllParams().floor_margin_m == TrackingParams().safety_margin_m
    assert AllParams(ground=GroundSegmentationParams(floor_margin_m=3.0)).floor_margin_m == 3.0


def test_a_wall_close_by_is_split_on_voxels_within_the_bound():
    """A 20 m wall 4 m ahead returns ~44,000 points: split on voxel centroids,
    every point still within max_part_radius_m of its part's centre."""
    origin = np.zeros(3)
    scan = lidar_scan(origin, np.zeros((0, 3)), np.zeros(0), LidarParams(),
                      statics=[GroundPlane(5.0), Box((4.0, 0.0, 0.0), (0.5, 20.0, 10.0))])
    out = perceive_scene(scan.points, TP, origin)
    wall = scan.hit_index == -4
    assert np.count_nonzero(wall) > 40_000 and out.moving.n_clusters == 0
    parts = out.static.clusters
    assert sum(p.shape[0] for p in parts) == np.count_nonzero(wall & ~out.ground.mask)
    assert np.unique(np.concatenate(parts), axis=0).shape[0] == sum(p.shape[0] for p in parts)
    lim = StructureParams().max_part_radius_m
    for sph, part in zip(out.static.spheres, parts, strict=True):
        d = np.linalg.norm(part - sph.center, axis=1).max()
        assert d <= lim + 1e-9 and sph.radius == pytest.approx(d + TP.safety_margin_m)
    # A wall of 20 m x 10 m seen from 4 m: tens of parts, each well filled.
    assert 30 <= out.static.n_clusters <= 120


@pytest.mark.parametrize(("centre", "radius"), [((-0.3, 0.4, 3.8), 1.9), ((0.5, -0.2, 4.0), 2.6),
                                                ((0.0, 0.0, 2.2), 1.0)])
def test_a_sphere_close_below_is_not_the_ground(centre, radius):
    """The cap of a sphere 1-2 m below the sensor fills the lower field; with
    clutter it once passed for the ground (all but a few thousand of its
    points lost to clustering). Now: no ground, one sphere cluster."""
    rng = np.random.default_rng(5)
    origin = np.zeros(3)
    scan = lidar_scan(origin, [centre], [radius], NOISY, rng=rng)
    d = rng.normal(size=(1000, 3))
    clutter = d / np.linalg.norm(d, axis=1, keepdims=True) * (20.0 * rng.random(1000)[:, None]
                                                              ** (1 / 3))
    pts = np.vstack([scan.points, clutter])
    out = perceive_scene(pts, TP, origin)
    assert not out.floor_found and not out.ground.mask.any()
    big = max(out.moving.spheres, key=lambda s: s.n_points)
    assert big.n_points >= len(scan.points)  # every point of the sphere is clustered


def test_floor_sphere_touches_the_floor_below_the_vehicle():
    from tubeavoid.guidance.floor import floor_sphere

    g = GroundPlane(5.0, slope_deg=4.0, slope_azimuth_deg=120.0)
    uav = np.array([3.0, -2.0, 1.0])
    e = floor_sphere(uav, g.normal, g.offset_m, 2.0, depth_m=5.0)
    assert e.radius == 7.0 and not e.velocity.any() and not e.acceleration.any()
    # Its top, right below the vehicle, is the floor: 2 m above the ground.
    top = e.position + e.radius * g.normal
    assert floor_height(top, g.normal, g.offset_m) == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(np.cross(uav - e.position, g.normal), 0.0, atol=1e-12)
    h = floor_height(uav, g.normal, g.offset_m)
    assert np.linalg.norm(uav - e.position) - e.radius == pytest.approx(h - 2.0, abs=1e-12)


def test_a_law_that_avoids_into_the_floor_decides_again_with_it():
    """A static part ahead whose bottom reaches below the floor, the vehicle
    2.2 m above the ground: a law whose first decision dives below the floor
    decides again with the floor sphere (id FLOOR_ID); every final setpoint
    is above the floor."""
    from tubeavoid.avoider import FLOOR_ID
    from tubeavoid.perception.bounding import BoundingSphere
    from tubeavoid.perception.pipeline import PerceptionOutput
    from tubeavoid.types import ObstacleEstimate

    origin = np.array([0.0, 0.0, 2.8])
    vel, goal = np.array([3.0, 0.0, 0.0]), np.array([30.0, 0.0, 2.8])
    ground_scan = lidar_scan(origin, np.zeros((0, 3)), np.zeros(0), LidarParams(),
                             statics=[GroundPlane(5.0)])
    c = np.array([7.0, 0.3, 2.2])
    part = BoundingSphere(c, 3.2, 10, "centroid", c, float("nan"), float("nan"), 1.2)
    redecided = []
    for law in ("tube", "tube-safe", "cone", "vo", "orca"):
        av = Avoider(AllParams(), law)
        av.step(0.0, ground_scan.points, origin, vel, goal)
        av._static = PerceptionOutput((part,), (np.tile(c, (10, 1)),))
        av._static_velocities = np.zeros((1, 3))  # the part at rest
        first = av._guide(origin, vel, goal, [ObstacleEstimate(c, np.zeros(3), np.zeros(3), 3.2)])
        out = av.step(0.05, None, origin, vel, goal)  # a lost scan: ground and part kept
        assert first.avoid and out.ground.found
        assert out.ground.height_above(out.setpoint) >= 2.0 - 1e-9
        below = first.aiming_point is not None and out.ground.height_above(
            first.aiming_point) < 2.0
        assert (FLOOR_ID in out.track_ids) == below
        if below:
            redecided.append(law)
            k = out.track_ids.index(FLOOR_ID)
            assert out.estimates[k].radius == pytest.approx(7.0)
    # Measured: all five laws first dive under the part, below the floor; with
    # the floor sphere they pass beside it (1.2 to 2.3 m further sideways).
    assert redecided == ["tube", "tube-safe", "cone", "vo", "orca"]
