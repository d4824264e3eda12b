"""Latency of the guidance functions on realistic encounters.

Run: ``python benchmarks/bench_guidance.py``. Prints the median (and 90th
percentile) wall time per call of ``tube_aiming_point`` with 1, 3 and 10
threatening obstacles and of ``cone_aiming_point``, ``vo_aiming_point`` (the
3-D velocity-obstacle sampler) and ``orca_aiming_point`` (ORCA-3D) on the
same inputs, with their default parameters.
Goals (issue 15): a decision with 3 threatening obstacles at most 1 ms and
with 10 at most 3 ms (median wall time), for ``tube`` and ``tube-safe``; the
sensor period is 50 ms and a flight computer is 3-5 times slower than this
machine. They are printed with their verdicts at the end. The machine is
shared: the table also gives the median process CPU time and the load
average, since wall time grows with other processes' load.

Encounters: the UAV is at the origin flying north (+x) at 3.4 m/s toward a
goal 30 m ahead; each obstacle is 8 to 20 m away, moves at 2 to 5 m/s across
the UAV's path (direction within 30 degrees of the crossing plane) timed to
meet the UAV where it crosses, with a random acceleration of at most
1 m/s^2 and r_s between 2.5 and 5 m (sphere plus 2 m margin). Only
encounters where every obstacle is on a collision course (eq. 4) are kept.
"""

from __future__ import annotations

import os
import time

import numpy as np

from tubeavoid.guidance import (
    ConeParams,
    ObstacleEstimate,
    TubeParams,
    cone_aiming_point,
    first_collision_times,
    tube_aiming_point,
)
from tubeavoid.guidance.orca import orca_aiming_point
from tubeavoid.guidance.tube_safe import tube_safe_aiming_point
from tubeavoid.guidance.vo import vo_aiming_point
from tubeavoid.params import ORCAParams, VOParams

UAV_SPEED = 3.4
GOAL = np.array([30.0, 0.0, 0.0])


def random_encounter(
    n_obstacles: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, list[ObstacleEstimate]]:
    """UAV position, velocity and ``n_obstacles`` threatening obstacles (NED, SI)."""
    r = np.zeros(3)
    v = np.array([UAV_SPEED, 0.0, 0.0])
    while True:
        obs = []
        while len(obs) < n_obstacles:
            x_cross = rng.uniform(8.0, 20.0)
            t_cross = x_cross / UAV_SPEED
            speed = rng.uniform(2.0, 5.0)
            azimuth = rng.uniform(0.0, 2.0 * np.pi)
            tilt = rng.uniform(-np.pi / 6, np.pi / 6)
            direction = np.array(
                [np.sin(tilt), np.cos(tilt) * np.cos(azimuth), np.cos(tilt) * np.sin(azimuth)]
            )
            radius = rng.uniform(2.5, 5.0)
            miss = rng.uniform(-0.5, 0.5, size=3) * radius
            acc = rng.uniform(-1.0, 1.0, size=3) / np.sqrt(3.0)
            vel0 = speed * direction - acc * t_cross
            p0 = np.array([x_cross, 0.0, 0.0]) + miss - vel0 * t_cross - 0.5 * acc * t_cross**2
            if 8.0 <= np.linalg.norm(p0 - r) <= 20.0:
                obs.append(ObstacleEstimate(p0, vel0, acc, radius))
        P = np.array([o.position for o in obs])
        V = np.array([o.velocity for o in obs])
        A = np.array([o.acceleration for o in obs])
        R = np.array([o.radius for o in obs])
        t1 = first_collision_times(r, v, P, V, A, R, 0.05, 20.0)
        if np.all(np.isfinite(t1)) and np.all(t1 > 0.0):
            return r, v, obs


def _latencies(fn, cases, params, repeats: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall and process-CPU seconds per call."""
    wall, cpu = [], []
    for r, v, obs in cases:
        fn(r, v, GOAL, obs, params=params)  # warm caches
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            fn(r, v, GOAL, obs, params=params)
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - t0)
    return np.array(wall), np.array(cpu)


def main() -> None:
    rng = np.random.default_rng(20240611)
    tube_p, cone_p, vo_p, orca_p = TubeParams(), ConeParams(), VOParams(), ORCAParams()
    rows = []
    safe_ratio = []
    goals = []
    for n in (1, 3, 10):
        cases = [random_encounter(n, rng) for _ in range(40)]
        decisions = [tube_aiming_point(r, v, GOAL, obs, params=tube_p) for r, v, obs in cases]
        n_cand = np.median([d.candidates.shape[0] for d in decisions])
        n_pruned = np.median([d.n_pruned for d in decisions])
        n_fallback = sum(d.fallback is not None for d in decisions)
        lt = _latencies(tube_aiming_point, cases, tube_p, repeats=5)
        lc = _latencies(cone_aiming_point, cases, cone_p, repeats=5)
        lv = _latencies(vo_aiming_point, cases, vo_p, repeats=5)
        lo = _latencies(orca_aiming_point, cases, orca_p, repeats=5)
        vo_d = [vo_aiming_point(r, v, GOAL, obs, params=vo_p) for r, v, obs in cases]
        orca_d = [orca_aiming_point(r, v, GOAL, obs, params=orca_p) for r, v, obs in cases]
        peers = (
            np.median([d.candidates.shape[0] for d in vo_d]),
            sum(d.fallback is not None for d in vo_d),
            sum(d.fallback is not None for d in orca_d),
        )
        ls = _latencies(tube_safe_aiming_point, cases, tube_p, repeats=5)
        safe_ratio.append((n, np.median(ls[1]) / np.median(lt[1]), np.median(ls[0])))
        rows.append((n, n_cand, n_pruned, n_fallback, lt, lc, lv, lo, peers))
        goals.append((n, np.median(lt[0]), np.median(ls[0])))

    print(f"{'obstacles':>9} {'candidates':>10} {'pruned':>7} {'fallbacks':>9} "
          f"{'tube median':>12} {'tube p90':>9} {'tube cpu':>9} "
          f"{'cone median':>12} {'cone p90':>9} {'vo median':>10} {'vo p90':>9} {'vo cpu':>9} "
          f"{'orca median':>12} {'orca p90':>9}")
    for n, n_cand, n_pruned, n_fb, (lt, ct), (lc, _), (lv, cv), (lo, _), _ in rows:
        print(
            f"{n:>9d} {n_cand:>10.0f} {n_pruned:>7.0f} {n_fb:>6d}/40 "
            f"{np.median(lt) * 1e3:>9.3f} ms {np.percentile(lt, 90) * 1e3:>6.3f} ms "
            f"{np.median(ct) * 1e3:>6.3f} ms "
            f"{np.median(lc) * 1e3:>9.3f} ms {np.percentile(lc, 90) * 1e3:>6.3f} ms "
            f"{np.median(lv) * 1e3:>7.3f} ms {np.percentile(lv, 90) * 1e3:>6.3f} ms "
            f"{np.median(cv) * 1e3:>6.3f} ms "
            f"{np.median(lo) * 1e3:>9.3f} ms {np.percentile(lo, 90) * 1e3:>6.3f} ms"
        )
    print()
    print(f"{'obstacles':>9} {'vo reachable candidates':>24} {'vo max_slack':>13} "
          f"{'orca least_violation':>21}")
    for n, *_, (vo_cand, vo_fb, orca_fb) in rows:
        print(f"{n:>9d} {vo_cand:>24.0f} {vo_fb:>10d}/40 {orca_fb:>18d}/40")
    print()
    print(f"{'obstacles':>9} {'tube-safe median':>17} {'tube-safe / tube (cpu)':>23}")
    for n, ratio, med in safe_ratio:
        print(f"{n:>9d} {med * 1e3:>14.3f} ms {ratio:>22.2f}x")
    print("(wall-clock median/p90 over 40 random encounters x 5 calls; 'tube cpu' is the")
    print(" median process CPU time, less sensitive to other load ('vo cpu' the same for vo);")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f" candidates and pruned are the tube's medians; n_phi = {tube_p.n_phi}; 1-minute "
          f"load average {load:.2f} on {os.cpu_count()} CPUs)")
    print()
    print("goals (issue 15, median wall time per decision):")
    limits = {3: 1.0, 10: 3.0}
    for n, tube_s, safe_s in goals:
        if n in limits:
            for law, sec in (("tube", tube_s), ("tube-safe", safe_s)):
                ms = sec * 1e3
                verdict = "met" if ms <= limits[n] else "NOT met"
                print(f"  {n:>2d} threats, {law:<9} {ms:6.3f} ms  "
                      f"(goal <= {limits[n]:g} ms: {verdict})")


if __name__ == "__main__":
    main()
