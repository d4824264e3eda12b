"""Write ``reference_summaries.json``: run summaries that later code must reproduce.

Run from the project root on the code whose behaviour is the reference::

    python tests/data/make_reference_summaries.py [--npz-dir DIR]

The runs are Sim I and Sim II with tube, cone and none, and a faulted Sim II
(range noise, point and scan dropout, latency, clutter) with tube, seed 7.
``wall_time_s`` is dropped (it is not behaviour). With ``--npz-dir`` the full
RunResults are saved too, for trajectory comparisons.

History: first written from b1498c4 (before the onboard-pipeline refactor,
which reproduced all seven summaries and trajectories bit for bit); the
``sim*_cone`` entries were rewritten when the cone baseline was rebuilt on the
sphere predicted at the collision time (issue 12), every other entry unchanged;
then all of them when the vehicle was calibrated to the paper's timeline
(faster attitude and velocity loops, square-root position loop, 3.6 m/s
cruise; issue 12); then again only to add the summary's new
``avoidance.first_aiming_point`` and ``first_avoid_obstacle`` keys (every
other value unchanged).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate

HERE = Path(__file__).parent


def faulted_sim2():
    """Sim II with range noise 0.02 m, point dropout 0.1, scan dropout 0.1,
    latency 0.1 s and 50 clutter points per scan."""
    s = load_scenario("sim2")
    params = dataclasses.replace(
        s.params,
        sensor=dataclasses.replace(s.params.sensor, range_noise_std_m=0.02, dropout_prob=0.1),
        faults=dataclasses.replace(
            s.params.faults, scan_dropout_prob=0.1, latency_s=0.1, clutter_points=50
        ),
    )
    return dataclasses.replace(s, params=params)


def reference_runs():
    """(key, scenario, algorithm, seed) of every reference run."""
    runs = []
    for name in ("sim1", "sim2"):
        for alg in ("tube", "cone", "none"):
            runs.append((f"{name}_{alg}", load_scenario(name), alg, None))
    runs.append(("sim2_faults_tube", faulted_sim2(), "tube", 7))
    return runs


def summary_without_wall(summary: dict) -> dict:
    """The summary minus its wall time."""
    return {k: v for k, v in summary.items() if k != "wall_time_s"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--npz-dir", default=None)
    ap.add_argument("--out", default=str(HERE / "reference_summaries.json"))
    args = ap.parse_args()
    out = {}
    for key, scen, alg, seed in reference_runs():
        res = simulate(scen, alg, seed=seed)
        out[key] = summary_without_wall(res.summary())
        if args.npz_dir:
            Path(args.npz_dir).mkdir(parents=True, exist_ok=True)
            res.save(Path(args.npz_dir) / f"{key}.npz")
        print(key, res.outcome, out[key]["min_separation_m"])
    Path(args.out).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
