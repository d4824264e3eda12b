"""Motion of structure clusters (tubeavoid.tracking.structure) and moving boxes in the world."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tubeavoid.avoider import STATIC_ID_BASE, Avoider
from tubeavoid.params import AllParams, LidarParams, StructureParams
from tubeavoid.perception.pipeline import perceive_scene
from tubeavoid.perception.split import voxel_centroids
from tubeavoid.scenario import ScenarioError, load_scenario, scenario_to_toml
from tubeavoid.sim import simulate
from tubeavoid.tracking.structure import (
    StructureMotion,
    register_translation,
    seen_through,
    surface_normals,
)
from tubeavoid.world import Box, GroundPlane, lidar_scan

SP = StructureParams()
NOISY = LidarParams(range_noise_std_m=0.02)


def _box_faces(rng, size=(10.0, 2.5, 4.5), n=3000):
    """Points on three faces of a box (x+, y-, z- of its own axes), centred at 0."""
    hx, hy, hz = (0.5 * s for s in size)
    face = rng.integers(0, 3, n)
    u = rng.uniform(-1.0, 1.0, (n, 3)) * np.array([hx, hy, hz])
    u[face == 0, 0] = hx
    u[face == 1, 1] = -hy
    u[face == 2, 2] = -hz
    return u


def _reps_tree(points):
    reps = voxel_centroids(points, SP.motion_voxel_m)[0]
    tree = cKDTree(reps)
    return reps, tree, surface_normals(reps, tree)


def test_registration_recovers_the_shift_of_a_box():
    rng = np.random.default_rng(3)
    pts = _box_faces(rng)
    _, tree, normals = _reps_tree(pts)
    shift = np.array([0.6, -1.4, 0.2])
    src = voxel_centroids(_box_faces(rng) + shift, SP.motion_voxel_m)[0]
    found, misfit = register_translation(src, tree, normals, 5.4, SP.motion_trim)
    np.testing.assert_allclose(found, -shift, atol=0.03)
    # The misfit (mean clipped nearest distance) is that of two samplings of
    # one surface, well under a voxel, and far below the misfit at rest.
    at_rest = float(np.mean(np.minimum(tree.query(src)[0], 5.4)))
    assert misfit < 0.5 * SP.motion_voxel_m < at_rest
    assert misfit < 0.25 * at_rest


def test_a_plane_sliding_along_itself_gets_no_tangential_motion():
    rng = np.random.default_rng(4)
    wall = np.column_stack([np.full(4000, 5.0), rng.uniform(-8, 8, 4000), rng.uniform(-4, 0, 4000)])
    _, tree, normals = _reps_tree(wall)
    moved = wall + np.array([0.5, 1.0, 0.0])  # 0.5 m along the normal, 1 m along the wall
    src = voxel_centroids(moved, SP.motion_voxel_m)[0]
    found, _ = register_translation(src, tree, normals, 5.4, SP.motion_trim)
    assert found[0] == pytest.approx(-0.5, abs=0.02)
    assert abs(found[1]) < 0.02 and abs(found[2]) < 0.02


def test_normals_of_a_plane_are_its_normal():
    rng = np.random.default_rng(5)
    plane = np.column_stack([rng.uniform(0, 4, 800), rng.uniform(0, 4, 800), np.full(800, 2.0)])
    reps, tree, normals = _reps_tree(plane)
    np.testing.assert_allclose(np.abs(normals[:, 2]), 1.0, atol=1e-6)


def _update(motion, origin, statics, t, rng):
    """Scan the statics at t from origin, perceive, and update ``motion``: (velocities, scene)."""
    scan = lidar_scan(origin, np.zeros((0, 3)), np.zeros(0), NOISY, time_s=t, rng=rng,
                      statics=[GroundPlane(4.0), *(s.at(t) for s in statics)])
    scene = perceive_scene(scan.points, sensor_origin=origin)
    return motion.update(t, scene.structure, scan.points, origin), scene


@pytest.mark.parametrize(("center", "yaw", "velocity"), [
    ((20.0, -8.0), 0.0, (-3.0, 0.0, 0.0)),   # driving at the sensor, front face on
    ((18.0, 4.0), 0.0, (-4.0, 0.0, 0.0)),
    ((-4.0, -14.0), 45.0, (2.0, 2.0, 0.0)),  # front face at about 40 degrees
])
def test_a_lorry_scanned_by_the_lidar_moves_at_its_velocity(center, yaw, velocity):
    # A lorry drives along its length, its front face in view of the sensor:
    # that face shows the motion (its long side slides along itself).
    rng = np.random.default_rng(6)
    lorry = Box((*center, 1.75), (10.0, 2.5, 4.5), yaw, velocity)
    motion = StructureMotion(SP)
    origin = np.zeros(3)
    found = []
    for k in range(21):  # 1 s at 20 Hz, the sensor hovering
        t = 0.05 * k
        v, scene = _update(motion, origin, [lorry], t, rng)
        assert len(scene.structure) == 1  # the lorry stands on the ground: structure
        found.append(v[0])
    found = np.array(found)
    # No earlier scan 0.25 s back for the first five: at rest.
    assert not found[:5].any()
    np.testing.assert_allclose(found[-8:], np.broadcast_to(velocity, (8, 3)), atol=0.15)


def test_a_lorry_passing_side_on_is_seen_moving_a_little_slower():
    # Its side in view and its front at 37 degrees: the strip of side it
    # drove into pairs with the earlier front face, and the registered speed
    # is 80-85 % of the true 4 m/s (measured), along the right direction.
    rng = np.random.default_rng(6)
    lorry = Box((12.0, -14.0, 1.75), (10.0, 2.5, 4.5), 90.0, (0.0, 4.0, 0.0))
    motion = StructureMotion(SP)
    found = [_update(motion, np.zeros(3), [lorry], 0.05 * k, rng)[0][0] for k in range(21)]
    for v in found[-8:]:
        assert 0.7 * 4.0 <= np.linalg.norm(v) <= 1.02 * 4.0
        assert abs(v[0]) < 0.1 and abs(v[2]) == 0.0


def test_motion_needs_the_earlier_free_space():
    # The same registration without the earlier scan's points (no free-space
    # evidence) leaves the lorry at rest.
    rng = np.random.default_rng(6)
    lorry = Box((20.0, -8.0, 1.75), (10.0, 2.5, 4.5), 0.0, (-3.0, 0.0, 0.0))
    motion = StructureMotion(SP)
    for k in range(21):
        t = 0.05 * k
        scan = lidar_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0), NOISY, time_s=t, rng=rng,
                          statics=[GroundPlane(4.0), lorry.at(t)])
        scene = perceive_scene(scan.points, sensor_origin=np.zeros(3))
        assert not motion.update(t, scene.structure).any()


def test_a_lorry_seen_by_one_side_only_gives_the_normal_component():
    # Sliding sideways past the sensor with only its long side in view, the
    # motion along that side is not observable: the measured velocity is the
    # component along the side's normal (the top is horizontal and not used).
    rng = np.random.default_rng(10)
    yaw = math.radians(60.0)
    lorry = Box((14.0, -6.0, 1.75), (10.0, 2.5, 4.5), 60.0, (0.0, 4.0, 0.0))
    motion = StructureMotion(SP)
    for k in range(21):
        t = 0.05 * k
        v = _update(motion, np.zeros(3), [lorry], t, rng)[0][0]
    normal = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    np.testing.assert_allclose(v, (4.0 * normal[1]) * normal, atol=0.15)


def test_static_structure_from_a_moving_sensor_stays_at_rest():
    rng = np.random.default_rng(7)
    wall = Box((18.0, 3.0, 1.0), (0.5, 14.0, 6.0), 10.0)
    pole = Box((12.0, -4.0, 0.0), (0.4, 0.4, 8.0))
    motion = StructureMotion(SP)
    for k in range(41):  # 2 s flying at 3 m/s along +x, 1 m/s down
        t = 0.05 * k
        origin = np.array([3.0 * t, 0.0, -1.0 + 1.0 * t])
        v, scene = _update(motion, origin, [wall, pole], t, rng)
        assert len(scene.structure) >= 1
        assert not v.any()


def test_track_motion_off_keeps_every_part_at_rest():
    rng = np.random.default_rng(8)
    lorry = Box((14.0, -6.0, 1.75), (10.0, 2.5, 4.5), 60.0, (0.0, 4.0, 0.0))
    motion = StructureMotion(dataclasses.replace(SP, track_motion=False))
    for k in range(21):
        t = 0.05 * k
        assert not _update(motion, np.zeros(3), [lorry], t, rng)[0].any()


def test_avoider_gives_the_parts_of_a_moving_lorry_its_velocity():
    rng = np.random.default_rng(9)
    lorry = Box((4.0, -14.0, 1.75), (10.0, 2.5, 4.5), 90.0, (0.0, 4.0, 0.0))
    av = Avoider(AllParams(), "tube-safe")
    origin, goal = np.zeros(3), np.array([40.0, 0.0, 0.0])
    for k in range(21):
        t = 0.05 * k
        scan = lidar_scan(origin, np.zeros((0, 3)), np.zeros(0), NOISY, time_s=t, rng=rng,
                          statics=[GroundPlane(4.0), lorry.at(t)])
        out = av.step(t + 0.02, scan.points, origin, np.zeros(3), goal, scan_time_s=t)
    parts = [(e, i) for e, i in zip(out.estimates, out.track_ids, strict=True)
             if i >= STATIC_ID_BASE]
    assert len(parts) == len(out.static.spheres) >= 3
    for (est, _), sph in zip(parts, out.static.spheres, strict=True):
        np.testing.assert_allclose(est.velocity, [0.0, 4.0, 0.0], atol=0.15)
        # Predicted from the scan time to the decision time (0.02 s).
        np.testing.assert_allclose(est.position, sph.center + 0.02 * est.velocity, atol=1e-12)
    np.testing.assert_allclose(out.static_velocities, [[0.0, 4.0, 0.0]] * len(parts), atol=0.15)


def test_structure_params_validation():
    with pytest.raises(ValueError, match="motion_min_speed_mps must be below"):
        StructureParams(motion_min_speed_mps=20.0, motion_max_speed_mps=5.0)
    with pytest.raises(ValueError, match="motion_min_free_points must be in"):
        StructureParams(motion_min_free_points=5000)
    with pytest.raises(ValueError, match="motion_lag_s"):
        StructureParams(motion_lag_s=10.0)
    with pytest.raises(ValueError, match="track_motion"):
        StructureParams(track_motion=1)


def test_a_roof_seen_from_above_gets_no_horizontal_shift():
    # A lorry's flat roof (tilted 1 mm/m), at rest, seen twice with 2 cm of
    # noise: every normal is near vertical, the horizontal shift is not
    # observable and the registration gives none (a relative threshold
    # inverted the noise: 1.5 m, i.e. 3 m/s).
    rng = np.random.default_rng(11)
    xy = rng.uniform([0.0, 0.0], [10.0, 2.5], (3000, 2))
    roof = np.column_stack([xy, 0.001 * xy[:, 0]])
    reps, tree, normals = _reps_tree(roof)
    again = roof + rng.normal(0.0, 0.02, roof.shape)
    src = voxel_centroids(again, SP.motion_voxel_m)[0]
    reg = register_translation(src, tree, normals, 5.4, SP.motion_trim, horizontal=True)
    assert reg is not None
    assert np.linalg.norm(reg[0][:2]) < 0.05 and reg[0][2] == 0.0


def test_box_at_time_and_validation():
    b = Box((1.0, 2.0, 3.0), (4.0, 2.0, 2.0), 30.0, (0.5, -1.0, 0.0))
    assert b.moves and b.at(2.0).center == (2.0, 0.0, 3.0)
    assert b.at(2.0).size == b.size and b.at(2.0).yaw_deg == 30.0
    still = Box((1.0, 2.0, 3.0), (4.0, 2.0, 2.0))
    assert not still.moves and still.at(5.0) is still
    with pytest.raises(ValueError, match="velocity"):
        Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 0.0, (math.nan, 0.0, 0.0))


_LORRY = """
name = "lorry"
duration_s = {duration}
[uav]
position = [0.0, 0.0, 0.0]
goal = [40.0, 0.0, 0.0]
[world]
ground_z_m = 4.0
[[static]]
type = "box"
center = [20.0, -26.0, 1.75]
size = [10.0, 2.5, 4.5]
yaw_deg = 90.0
velocity = {velocity}
"""


def test_scenario_velocity_key_round_trip_and_limits(tmp_path):
    f = tmp_path / "lorry.toml"
    f.write_text(_LORRY.format(duration=20.0, velocity="[0.0, 4.0, 0.0]"))
    sc = load_scenario(f)
    box = sc.statics[1]
    assert box.velocity == (0.0, 4.0, 0.0)
    g = tmp_path / "again.toml"
    g.write_text(scenario_to_toml(sc))
    assert load_scenario(g).statics[1].velocity == (0.0, 4.0, 0.0)
    f.write_text(_LORRY.format(duration=20.0, velocity="[0.0, 4.0]"))
    with pytest.raises(ScenarioError, match=r"static\[0\]\.velocity"):
        load_scenario(f)
    f.write_text(_LORRY.format(duration=20.0, velocity="[0.0, 1e6, 0.0]"))
    with pytest.raises(ScenarioError, match=r"static\[0\]\.velocity: speed is above the limit"):
        load_scenario(f)
    f.write_text(_LORRY.format(duration=20.0, velocity="[40.0, 40.0, 0.0]"))  # 56.6 m/s
    with pytest.raises(ScenarioError, match=r"speed 56.5685 m/s is above the limit of 50 m/s"):
        load_scenario(f)
    f.write_text(_LORRY.format(duration=20.0, velocity="[0.0, 4.0, 1.0]"))
    with pytest.raises(ScenarioError, match=r"static\[0\]\.velocity: a box drives on the ground"):
        load_scenario(f)


def test_the_separation_is_to_the_moved_lorry_and_it_can_run_the_vehicle_down(tmp_path):
    # 'none' flies to +y at its cruise speed, a lorry chases it at 8 m/s: the
    # logged static separation is the distance to the box moved to each tick,
    # and the run ends in a collision when it falls below the body radius.
    f = tmp_path / "chase.toml"
    text = _LORRY.format(duration=12.0, velocity="[0.0, 8.0, 0.0]").replace(
        "goal = [40.0, 0.0, 0.0]", "goal = [0.0, 40.0, 0.0]").replace(
        "center = [20.0, -26.0, 1.75]", "center = [0.0, -14.0, 1.75]")
    f.write_text(text)
    sc = load_scenario(f)
    r = simulate(sc, algorithm="none")
    s = r.summary()
    assert s["outcome"] == "collision"
    lorry, ground = sc.statics[1], sc.statics[0]
    n = r.static_separation.size
    times = r.t[:n]
    pos = r.state[:n, :3]
    truth = np.array([min(float(lorry.at(t).signed_distance(p)[0]),
                          float(ground.signed_distance(p)[0]))
                      for t, p in zip(times, pos, strict=True)])
    np.testing.assert_allclose(r.static_separation, truth, atol=1e-9)
    assert truth[-1] < 0.4 <= truth[-2]
    assert s["collision_time_s"] == pytest.approx(times[-1])


def test_seen_through_counts_points_in_front_of_the_earlier_returns():
    # Earlier: a wall 10 m north, every 0.25 degrees over +-10 degrees of
    # azimuth and elevation (every bin of the 0.5 degree grid has returns).
    ang = np.radians(np.arange(-10.0, 10.01, 0.25))
    az, el = np.meshgrid(ang, ang)
    d = np.column_stack([np.cos(el.ravel()) * np.cos(az.ravel()),
                         np.cos(el.ravel()) * np.sin(az.ravel()), -np.sin(el.ravel())])
    wall = d * (10.0 / d[:, :1])  # the plane x = 10 m
    centre = np.radians(np.arange(-5.0, 5.01, 1.0))
    a, e = np.meshgrid(centre, centre)
    u = np.column_stack([np.cos(e.ravel()) * np.cos(a.ravel()),
                         np.cos(e.ravel()) * np.sin(a.ravel()), -np.sin(e.ravel())])
    n = u.shape[0]
    for x, free in ((8.0, n), (9.7, 0), (10.0, 0), (12.0, 0)):
        pts = u * (x / u[:, :1])
        assert seen_through(pts, wall, np.zeros(3), 0.5, 0.5, 0.5) == (free, n), x
    # Straight up there was no earlier return: nothing is known there.
    up = np.array([[0.0, 0.0, -5.0], [0.1, 0.0, -5.0]])
    assert seen_through(up, wall, np.zeros(3), 0.5, 0.5, 0.5) == (0, 0)


def test_seen_through_skips_non_finite_points():
    """NaN or infinite points (here and in the earlier scan) are neither free
    nor known: they have no direction to look along."""
    wall = np.array([[10.0, y, z] for y in np.linspace(-1, 1, 9) for z in np.linspace(-1, 1, 9)])
    bad = np.array([[np.nan, 1.0, 1.0], [np.inf, 0.0, 0.0], [5.0, 0.0, -np.inf]])
    assert seen_through(bad, wall, np.zeros(3), 0.5, 0.5, 0.5) == (0, 0)
    front = np.array([[5.0, 0.0, 0.0]])
    assert seen_through(front, np.vstack([wall, bad]), np.zeros(3), 0.5, 0.5, 0.5) == \
        seen_through(front, wall, np.zeros(3), 0.5, 0.5, 0.5)
