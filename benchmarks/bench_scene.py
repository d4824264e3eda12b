"""Milliseconds per scan of the onboard pipeline on scans with ground returns
(issue 17): ground segmentation, clustering of the rest, the structure split
(``perceive_scene``) and a whole ``Avoider.step`` per law.

The scene: flat ground 3, 5 or 10 m below, a 12 m pole, a wall and one sphere,
at the default 0.5 degree grid and 20 m range; medians of 7 calls.

Run: python benchmarks/bench_scene.py
"""

from __future__ import annotations

import time

import numpy as np

from tubeavoid.avoider import Avoider
from tubeavoid.params import GroundSegmentationParams, LidarParams, TrackingParams
from tubeavoid.perception.ground import segment_ground
from tubeavoid.perception.pipeline import perceive, perceive_scene
from tubeavoid.world import GROUND_HIT, Box, Cylinder, GroundPlane, lidar_scan

REPEATS = 7


def _ms(f) -> float:
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    tp, gp = TrackingParams(), GroundSegmentationParams()
    origin = np.zeros(3)
    centres, radii = np.array([[10.0, -1.0, -1.0]]), np.array([1.0])
    goal = np.array([30.0, 0.0, 0.0])
    for h in (3.0, 5.0, 10.0):
        for sigma in (0.0, 0.02):
            par = LidarParams(range_noise_std_m=sigma)
            statics = [GroundPlane(h), Cylinder((8.0, 2.0, h), 0.3, 12.0),
                       Box((15.0, -4.0, h - 4.0), (0.5, 6.0, 8.0), 20.0)]

            def scan_once(par=par, statics=statics):
                return lidar_scan(origin, centres, radii, par, statics=statics,
                                  rng=np.random.default_rng(0))

            scan = scan_once()
            pts = scan.points
            seg = segment_ground(pts, gp, origin)
            rest = pts[~seg.mask]
            out = perceive_scene(pts, tp, origin)
            n_ground = int(np.count_nonzero(scan.hit_index == GROUND_HIT))
            line = (f"ground {h:4.1f} m, noise {sigma:.2f} m: {len(pts)} points, {n_ground} "
                    f"ground, {out.static.n_clusters} static parts | lidar_scan "
                    f"{_ms(scan_once):.1f} ms, segment_ground "
                    f"{_ms(lambda pts=pts: segment_ground(pts, gp, origin)):.1f} ms, "
                    f"perceive(rest) {_ms(lambda rest=rest: perceive(rest, tp, origin)):.1f} ms,"
                    f" perceive_scene {_ms(lambda pts=pts: perceive_scene(pts, tp, origin)):.1f}"
                    " ms")
            print(line, flush=True)
    scan = lidar_scan(origin, centres, radii, LidarParams(),
                      statics=[GroundPlane(5.0), Cylinder((8.0, 2.0, 5.0), 0.3, 12.0),
                               Box((15.0, -4.0, 1.0), (0.5, 6.0, 8.0), 20.0)])
    for law in ("tube", "tube-safe", "cone", "vo", "orca"):
        av = Avoider(algorithm=law)
        k = iter(range(10_000))

        def step(av=av, k=k):
            return av.step(0.05 * next(k), scan.points, origin, np.array([3.0, 0.0, 0.0]), goal)

        step()
        print(f"Avoider.step ({law}, ground 5 m, {len(step().estimates)} estimates): "
              f"{_ms(step):.1f} ms", flush=True)
    plain = lidar_scan(origin, centres, radii, LidarParams()).points
    print(f"spheres only ({len(plain)} points): perceive "
          f"{_ms(lambda: perceive(plain, tp, origin)):.2f} ms, perceive_scene "
          f"{_ms(lambda: perceive_scene(plain, tp, origin)):.2f} ms")


if __name__ == "__main__":
    main()
