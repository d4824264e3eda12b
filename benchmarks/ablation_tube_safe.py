"""Ablation of ``tube-safe``: each change alone and each change removed, on the same encounters.

Run: ``python benchmarks/ablation_tube_safe.py [--n 100] [--seed 11] [--workers 2]``.
Flies the campaign generator's encounters ``0 .. n-1`` of ``--seed`` (the
development seed 11 by default, not the evaluation seed 2026) with the paper's
tube and with ``tube-safe`` under every switch setting of ``TubeSafeParams``,
each run with the encounter's own seed, and prints one Markdown row per
variant: collisions, runs below the 2 m margin (of the designed collision
courses), minimum-separation median and 5th percentile, goal rate, median time
overhead over the encounter's obstacle-free straight flight, and the mean CPU
time of a run.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import time

import numpy as np

from tubeavoid.campaign.generator import generate_encounters
from tubeavoid.sim import simulate

_OFF = {
    "clearance_slack_m": 0.0, "goal_path_threats": False, "lead_time_s": 0.0,
    "min_lookahead_s": 0.0, "full_speed_escape": False, "turn_check": False,
    "occlusion_coast_s": 0.0, "stale_scan_hold_s": 0.0,
    "ranking": "goal", "pass_horizon_s": 0.0, "tube_step_s": None,
    "track_usable_s": 0.0, "young_threat_s": 0.0,
}  # fmt: skip
_ON = {
    "clearance_slack_m": 0.1, "goal_path_threats": True, "min_lookahead_s": 1.5,
    "full_speed_escape": True, "turn_check": True, "occlusion_coast_s": 2.0,
    "ranking": "path", "pass_horizon_s": 5.0, "tube_step_s": 0.04,
    "track_usable_s": 0.5, "young_threat_s": 1.5,
}  # fmt: skip
"""The changes on by default (the stale-scan hold acts only on lost scans, none here)."""
PREVIOUS = {"ranking": "goal", "pass_horizon_s": 0.0, "clearance_slack_m": 0.4,
            "tube_step_s": None, "track_usable_s": 0.0}
"""The defaults before the early tracks (goal ranking, slack 0.4 m, no pass horizon)."""
VARIANTS: dict[str, tuple[str, dict]] = {
    "tube (the paper)": ("tube", {}),
    "tube-safe, every change off": ("tube-safe", _OFF),
    **{f"only {k}": ("tube-safe", {**_OFF, k: v}) for k, v in _ON.items()},
    "only lead_time_s 0.3": ("tube-safe", {**_OFF, "lead_time_s": 0.3}),
    **{f"all but {k}": ("tube-safe", {k: _OFF[k]}) for k in _ON},
    "tube-safe (all on, the defaults)": ("tube-safe", {}),
    "defaults + lead_time_s 0.3": ("tube-safe", {"lead_time_s": 0.3}),
    "previous defaults (goal ranking, slack 0.4, no pass horizon, no early tracks)": (
        "tube-safe", PREVIOUS),
}
"""Variant label -> (algorithm, TubeSafeParams overrides)."""


def _run(task):
    enc, label = task
    algorithm, overrides = VARIANTS[label]
    scen = enc.scenario()
    if overrides:
        safe = dataclasses.replace(scen.params.tube_safe, **overrides)
        scen = dataclasses.replace(scen, params=dataclasses.replace(scen.params, tube_safe=safe))
    t0 = time.process_time()
    s = simulate(scen, algorithm, seed=enc.sim_seed).summary()
    cpu = time.process_time() - t0
    return label, enc.id, enc.clear, s["outcome"], s["min_separation_m"], s["goal_time_s"], cpu


def _straight(enc):
    """Goal time of the obstacle-free straight flight (the campaign's reference)."""
    scen = dataclasses.replace(enc.scenario(), obstacles=())
    return enc.id, simulate(scen, "none", seed=enc.sim_seed, perception=False).goal_time_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", default=None,
                    help="Variant labels to fly, separated by ';' (default: every row).")
    args = ap.parse_args()
    labels = list(VARIANTS) if args.only is None else [x.strip() for x in args.only.split(";")]
    unknown = [x for x in labels if x not in VARIANTS]
    if unknown:
        ap.error(f"--only: unknown variant(s) {unknown}; known: {list(VARIANTS)}")
    encounters = generate_encounters(args.n, args.seed)
    tasks = [(e, label) for e in encounters for label in labels]
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(args.workers) as pool:
        rows = pool.map(_run, tasks, chunksize=1)
        straight = dict(pool.map(_straight, encounters))
    n_course = sum(not e.clear for e in encounters)
    print(f"| variant | collisions | below 2 m (of {n_course} collision courses) | "
          "min sep median / 5th pct (m) | goal reached | time overhead median (s) | "
          "CPU per run (s) |")
    print("|---|---|---|---|---|---|---|")
    for label in labels:
        own = [r for r in rows if r[0] == label]
        coll = sum(r[3] == "collision" for r in own)
        below = sum(r[4] < 2.0 for r in own if not r[2])
        sep = np.array([r[4] for r in own])
        over = [r[5] - straight[r[1]] for r in own if r[5] is not None]
        print(f"| {label} | {coll}/{len(own)} | {below} | {np.median(sep):.2f} / "
              f"{np.percentile(sep, 5):.2f} | {len(over)}/{len(own)} | "
              f"{np.median(over):.2f} | {np.mean([r[6] for r in own]):.2f} |")
    print(f"({len(rows)} runs in {time.perf_counter() - t0:.0f} s, {args.workers} workers, "
          f"seed {args.seed}; CPU: process time of one run, mean)")


if __name__ == "__main__":
    main()
