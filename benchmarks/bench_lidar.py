"""Milliseconds per LiDAR scan, rays cast and points returned (default LidarParams);
scans with the ground and static primitives, and ground segmentation.

Run: python benchmarks/bench_lidar.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from tubeavoid.params import LidarParams
from tubeavoid.perception import segment_ground
from tubeavoid.world import (
    GROUND_HIT,
    Box,
    Cylinder,
    GroundPlane,
    ObstacleMotion,
    lidar_scan,
    obstacle_positions,
    static_separation,
)
from tubeavoid.world.lidar import _window, ray_grid


def _direction(az_deg: float, el_deg: float) -> np.ndarray:
    a, e = math.radians(az_deg), math.radians(el_deg)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])


def _rays_cast(origin, centers, radii, par: LidarParams) -> int:
    az, el = ray_grid(par)
    rel = np.asarray(centers, float) - origin
    total = 0
    sin_inc = math.sin(math.radians(par.max_incidence_deg))
    for c, r in zip(rel, radii, strict=True):
        dist = float(np.linalg.norm(c))
        if dist > r and dist - r < par.range_m:
            rows, cols = _window(c, dist, float(r), par.range_m, sin_inc, az.size, el.size)
            total += rows.size * cols.size
    return total


def _time_ms(fn, block_s: float = 0.05, repeats: int = 9) -> tuple[float, float]:
    """Best and median milliseconds per call over ``repeats`` timed blocks.

    The best block is the figure to compare (least disturbed by other load on
    the machine); the median shows the spread.
    """
    fn()
    n = 1
    t0 = time.perf_counter()
    fn()
    per = max(time.perf_counter() - t0, 1e-6)
    n = max(int(block_s / per), 1)
    blocks = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        blocks.append(1e3 * (time.perf_counter() - t0) / n)
    return min(blocks), float(np.median(blocks))


def main() -> None:
    par = LidarParams()
    o = np.zeros(3)
    sim1 = ObstacleMotion(2.9, [23.5, 7.1, 38.4], [-2.6, -3.8, -3.2], [0.7, 0.9, -1.2])
    # Vehicle on the straight path (3.5 m/s^2 to a 3.4 m/s cruise) at 3.35 s: x = 9.74 m.
    x_sim1 = np.array([0.5 * 3.4**2 / 3.5 + 3.4 * (3.35 - 3.4 / 3.5), 0.0, 0.0])
    cases = {
        "1 sphere r=2.0 at 19 m": ([19.0 * _direction(20.0, 5.0)], [2.0]),
        "1 sphere r=1.0 at 19 m": ([19.0 * _direction(20.0, 5.0)], [1.0]),
        "3 spheres r=1-2.5 at 5-15 m": (
            [5.0 * _direction(10, 0), 10.0 * _direction(-30, 10), 15.0 * _direction(60, -20)],
            [1.0, 2.0, 2.5],
        ),
        "1 sphere r=2.9 at 3 m": ([3.0 * _direction(0, 0)], [2.9]),
        "1 sphere r=2.9 at 10 m, 60 deg below": ([10.0 * _direction(0, -60)], [2.9]),
        "Sim I at t=3.35 s (first scan)": ([sim1.position_at(3.35) - x_sim1], [2.9]),
        "no sphere in range": ([[40.0, 0.0, 0.0]], [2.0]),
    }
    print(
        f"LidarParams: {par.azimuth_resolution_deg} x {par.elevation_resolution_deg} deg, "
        f"range {par.range_m} m, max incidence {par.max_incidence_deg} deg"
    )
    az, el = ray_grid(par)
    print(f"full grid: {az.size} x {el.size} = {az.size * el.size} rays\n")
    print(f"{'case':40s} {'best ms':>8s} {'median':>8s} {'rays cast':>10s} {'points':>8s}")
    for name, (centers, radii) in cases.items():
        centers = np.asarray(centers, float)
        scan = lidar_scan(o, centers, radii, par)
        best, med = _time_ms(lambda c=centers, r=radii: lidar_scan(o, c, r, par))
        rays = _rays_cast(o, centers, radii, par)
        print(f"{name:40s} {best:8.3f} {med:8.3f} {rays:10d} {scan.points.shape[0]:8d}")

    noisy = LidarParams(range_noise_std_m=0.02, dropout_prob=0.1)
    rng = np.random.default_rng(0)
    centers, radii = cases["3 spheres r=1-2.5 at 5-15 m"]
    best, med = _time_ms(lambda: lidar_scan(o, centers, radii, noisy, rng=rng))
    print(f"{'3 spheres, noise 0.02 m + 10% dropout':40s} {best:8.3f} {med:8.3f}")
    best, med = _time_ms(lambda: lidar_scan(o, centers, radii, par, windowed=False), 0.2, 5)
    print(
        f"{'3 spheres, all rays (validation path)':40s} {best:8.3f} {med:8.3f} "
        f"{az.size * el.size:10d}"
    )

    obs = [
        sim1,
        ObstacleMotion(1.0, [30, 0, 0], [0, 1, 0], [0, 0, 0]),
        ObstacleMotion(
            2.0, [20, 5, 0], [0, -1, 0], [0.1, 0, 0], ((1.0, [0, 0.5, 0]), (3.0, [0, 0, 0]))
        ),
    ]
    best, med = _time_ms(lambda: obstacle_positions(obs, 2.345))
    print(
        f"\nobstacle_positions, 3 obstacles (one maneuvering): "
        f"best {1e3 * best:.1f} us, median {1e3 * med:.1f} us per call"
    )

    statics_section(par, sim1, x_sim1)


def _poles(ground_z: float) -> list[Cylinder]:
    """Ten poles standing on the ground, 4-18 m around the vehicle."""
    rng = np.random.default_rng(3)
    poles = []
    for _ in range(10):
        r, a = rng.uniform(4.0, 18.0), rng.uniform(0.0, 2.0 * math.pi)
        poles.append(Cylinder((r * math.cos(a), r * math.sin(a), ground_z),
                              float(rng.uniform(0.1, 0.4)), float(rng.uniform(4.0, 12.0))))
    return poles


def statics_section(par: LidarParams, sim1: ObstacleMotion, x_sim1: np.ndarray) -> None:
    """Scans with the ground and static primitives (``statics=``), then ground
    segmentation of the same scans."""
    o = np.zeros(3)
    none3, none = np.zeros((0, 3)), np.zeros(0)
    three_c = np.array([[5.0, 1.0, 0.0], [-6.0, 8.0, -1.0], [12.0, -6.0, 3.0]])
    three_r = np.array([1.0, 2.0, 1.5])
    cases = {
        "ground 3 m below": (none3, none, [GroundPlane(3.0)]),
        "ground 5 m below": (none3, none, [GroundPlane(5.0)]),
        "ground 10 m below": (none3, none, [GroundPlane(10.0)]),
        "ground 5 m, 3 deg slope": (none3, none, [GroundPlane(5.0, 3.0, 40.0)]),
        "ground 5 m + Sim I sphere (first scan)": (
            np.array([sim1.position_at(3.35) - x_sim1]), np.array([2.9]), [GroundPlane(5.0)]),
        "10 poles, no ground": (none3, none, _poles(5.0)),
        "ground 5 m + 10 poles": (none3, none, [GroundPlane(5.0), *_poles(5.0)]),
        "ground 5 m + 10 poles + 3 spheres": (three_c, three_r, [GroundPlane(5.0), *_poles(5.0)]),
        "ground 5 m + wall 30 x 10 m at 4 m": (
            none3, none, [GroundPlane(5.0), Box((4.0, 0.0, 0.0), (0.5, 30.0, 10.0), 10.0)]),
        "3 spheres, statics=None (reference)": (three_c, three_r, None),
    }
    print(f"\nwith statics (lidar_scan(..., statics=...)); ground returns only where the "
          f"incidence is <= {par.max_incidence_deg:g} deg")
    print(f"{'case':40s} {'best ms':>8s} {'median':>8s} {'points':>8s} {'ground':>8s}")
    scans = {}
    for name, (c, r, st) in cases.items():
        scan = lidar_scan(o, c, r, par, statics=st)
        scans[name] = scan
        best, med = _time_ms(lambda c=c, r=r, st=st: lidar_scan(o, c, r, par, statics=st))
        n_g = int(np.count_nonzero(scan.hit_index == GROUND_HIT))
        print(f"{name:40s} {best:8.3f} {med:8.3f} {scan.points.shape[0]:8d} {n_g:8d}")
    noisy = LidarParams(range_noise_std_m=0.02)
    c, r, st = cases["ground 5 m + 10 poles + 3 spheres"]
    rng = np.random.default_rng(0)
    best, med = _time_ms(lambda: lidar_scan(o, c, r, noisy, rng=rng, statics=st))
    print(f"{'  same, noise 0.02 m':40s} {best:8.3f} {med:8.3f}")
    best, med = _time_ms(lambda: lidar_scan(o, c, r, par, statics=st, windowed=False), 0.2, 5)
    print(f"{'  same, all rays (validation path)':40s} {best:8.3f} {med:8.3f}")

    print("\nsegment_ground (default GroundSegmentationParams, sensor position given)")
    print(f"{'scan':40s} {'best ms':>8s} {'median':>8s} {'points':>8s} {'mis-gnd':>8s} "
          f"{'gnd-left':>8s}")
    scans["ground 5 m + 10 poles + 3 spheres, noise 0.02"] = lidar_scan(
        o, c, r, noisy, rng=np.random.default_rng(1), statics=st)
    for name in ("ground 3 m below", "ground 5 m below", "ground 10 m below",
                 "ground 5 m, 3 deg slope", "ground 5 m + 10 poles + 3 spheres",
                 "ground 5 m + 10 poles + 3 spheres, noise 0.02",
                 "ground 5 m + wall 30 x 10 m at 4 m"):
        scan = scans[name]
        seg = segment_ground(scan.points, sensor_origin=o)
        best, med = _time_ms(lambda p=scan.points: segment_ground(p, sensor_origin=o))
        truth = scan.hit_index == GROUND_HIT
        mis = int(np.count_nonzero(seg.mask & ~truth))
        left = int(np.count_nonzero(~seg.mask & truth))
        print(f"{name:40s} {best:8.3f} {med:8.3f} {scan.points.shape[0]:8d} {mis:8d} {left:8d}")

    st = [GroundPlane(5.0), *_poles(5.0)]
    pos = np.array([1.0, 2.0, -0.5])
    best, med = _time_ms(lambda: static_separation(pos, st))
    print(f"\nstatic_separation, ground + 10 poles: best {1e3 * best:.1f} us, "
          f"median {1e3 * med:.1f} us per call")


if __name__ == "__main__":
    main()
