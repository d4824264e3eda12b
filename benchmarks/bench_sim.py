"""Simulation speed: simulated seconds per wall second for the paper's scenarios.

Run: python benchmarks/bench_sim.py [--repeat N]

Two groups of rows, every one with the 0.5-degree LiDAR scanning at 20 Hz:

* ``world``: vehicle, controller, moving obstacles, LiDAR and the loop's logs,
  flying straight to the goal (``simulate(..., perception=False)``): the
  simulation of project issue 2, which had no perception yet.
* ``closed loop``: the same plus clustering, tracking and guidance at every
  scan (``tubeavoid run``).

Each row runs the scenario ``--repeat`` times and gives the best and the
median wall time and the real-time factor of each; the best is the figure
least disturbed by other load on the machine. Sim I is also run with a
1-degree LiDAR (about a quarter of the points) to show how the cost scales
with the number of returns. Targets on this 2-core machine: Sim I with the
LiDAR on at least 50 times real time (issue 2); closed loop with the tube,
Sim I at least 60 and Sim II at least 40 times real time, the LiDAR
resolution and the control rate unchanged (issue 15).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from tubeavoid.scenario import Scenario, load_scenario
from tubeavoid.sim import simulate


def _coarse(scen: Scenario, res_deg: float) -> Scenario:
    sensor = dataclasses.replace(
        scen.params.sensor, azimuth_resolution_deg=res_deg, elevation_resolution_deg=res_deg
    )
    return dataclasses.replace(scen, params=dataclasses.replace(scen.params, sensor=sensor))


def _time_run(scen: Scenario, algorithm: str, perception: bool, repeat: int):
    walls = []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = simulate(scen, algorithm, perception=perception)
        walls.append(time.perf_counter() - t0)
    assert result is not None
    return float(result.t[-1]), min(walls), statistics.median(walls), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    sim1, sim2 = load_scenario("sim1"), load_scenario("sim2")
    cases = [
        ("world", "sim1", "none", sim1, False),
        ("world", "sim2", "none", sim2, False),
        ("world", "sim1 @1.0 deg", "none", _coarse(sim1, 1.0), False),
        ("closed loop", "sim1", "none", sim1, True),
        ("closed loop", "sim1", "tube", sim1, True),
        ("closed loop", "sim1", "cone", sim1, True),
        ("closed loop", "sim2", "none", sim2, True),
        ("closed loop", "sim2", "tube", sim2, True),
        ("closed loop", "sim2", "cone", sim2, True),
        ("closed loop", "sim1 @1.0 deg", "tube", _coarse(sim1, 1.0), True),
    ]
    print(f"best and median of {args.repeat} runs; x = simulated s per wall s")
    print(
        f"{'group':<12}{'scenario':<15}{'algorithm':<10}{'sim s':>7}{'best s':>9}"
        f"{'x best':>8}{'median s':>10}{'x median':>10}{'points':>9}"
    )
    factor = {}
    for group, name, algorithm, scen, perception in cases:
        sim_s, best, median, result = _time_run(scen, algorithm, perception, args.repeat)
        factor[(group, name, algorithm)] = sim_s / best
        print(
            f"{group:<12}{name:<15}{algorithm:<10}{sim_s:>7.2f}{best:>9.3f}{sim_s / best:>8.1f}"
            f"{median:>10.3f}{sim_s / median:>10.1f}{int(result.scan_n_points.sum()):>9d}"
        )
    world = factor[("world", "sim1", "none")]
    full = factor[("closed loop", "sim1", "tube")]
    full2 = factor[("closed loop", "sim2", "tube")]
    print(
        f"\nissue 2 target, Sim I with the LiDAR on >= 50x real time: world {world:.0f}x "
        f"({'met' if world >= 50 else 'NOT met'}); closed loop with the tube "
        f"{full:.0f}x ({'met' if full >= 50 else 'NOT met'})"
    )
    print(
        f"issue 15 target, closed loop with the tube, Sim I >= 60x: {full:.0f}x "
        f"({'met' if full >= 60 else 'NOT met'}); Sim II >= 40x: {full2:.0f}x "
        f"({'met' if full2 >= 40 else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
