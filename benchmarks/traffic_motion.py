"""Lorries crossing the path: structure motion on and off, every law, the same encounters.

A lorry (a box on the ground, 6-12 m long) drives across the vehicle's path;
it stands on the ground and no sphere fits it, so the onboard pipeline treats
it as structure (``tubeavoid.perception.pipeline.perceive_scene``). With
``[structure] track_motion = false`` its parts are at rest, as they were
before :class:`tubeavoid.tracking.structure.StructureMotion`; with it on (the
default) a lorry seen to move gives its parts its velocity.

Each encounter is drawn from one seed (``--seed`` + index): ground 3-4.5 m
below the start, goal 30-40 m ahead, one lorry 3.5-5 m tall (its roof above
the flight altitude) driving at 2-8 m/s along its length, crossing the path at
45-135 degrees 4-9 s after the start, where the vehicle would be at 3.4 m/s
(a near hit: the lorry's centre passes within 3 m of that point). Every law
flies every encounter twice (motion on / off); the table gives collisions,
runs below the 2 m margin and goals with 95 % Wilson intervals, plus the
paired counts of encounters that only one mode fails.

With ``--urban FOLDER`` it checks the other side instead: structure at rest.
It flies the first of ``--algorithms`` on the first ``--n`` encounters of an urban campaign
folder (flown before structure motion existed), counts the free-space tests
of :class:`~tubeavoid.tracking.structure.StructureMotion` and the clusters
they pass, and compares each run's outcome, goal time and minimum separation
with the folder's row.

Usage::

    python benchmarks/traffic_motion.py --n 40 --algorithms tube-safe,tube,vo --workers 2
    python benchmarks/traffic_motion.py --urban urban-ext --n 30 --algorithms tube-safe
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from tubeavoid.campaign.stats import wilson_interval
from tubeavoid.scenario import scenario_from_toml
from tubeavoid.sim import simulate

_CRUISE_MPS = 3.4


def encounter(seed: int) -> str:
    """The TOML text of one lorry encounter, drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    ground = float(rng.uniform(3.0, 4.5))
    goal = float(rng.uniform(30.0, 40.0))
    length = float(rng.uniform(6.0, 12.0))
    width = float(rng.uniform(2.2, 2.6))
    height = float(rng.uniform(3.5, 5.0))
    speed = float(rng.uniform(2.0, 8.0))
    cross = math.radians(float(rng.uniform(45.0, 135.0)) * (1 if rng.random() < 0.5 else -1))
    t_cross = float(rng.uniform(4.0, 9.0))
    offset = rng.uniform(-3.0, 3.0, 2)
    heading = np.array([math.cos(cross), math.sin(cross), 0.0])
    meet = np.array([min(_CRUISE_MPS * t_cross, goal - 8.0) + offset[0], offset[1], 0.0])
    start = meet - heading * speed * t_cross
    centre = [float(start[0]), float(start[1]), ground - 0.5 * height]
    vel = (heading * speed).tolist()
    return f"""name = "lorry-{seed}"
duration_s = 25.0
[uav]
position = [0.0, 0.0, 0.0]
goal = [{goal!r}, 0.0, 0.0]
[world]
ground_z_m = {ground!r}
[[static]]
type = "box"
center = [{centre[0]!r}, {centre[1]!r}, {centre[2]!r}]
size = [{length!r}, {width!r}, {height!r}]
yaw_deg = {math.degrees(cross)!r}
velocity = [{vel[0]!r}, {vel[1]!r}, 0.0]
"""


def _fly(job: tuple[int, str, bool]) -> dict:
    seed, algorithm, motion = job
    sc = scenario_from_toml(encounter(seed), f"lorry-{seed}")
    p = sc.params
    sc = dataclasses.replace(sc, params=dataclasses.replace(
        p, structure=dataclasses.replace(p.structure, track_motion=motion)))
    s = simulate(sc, algorithm=algorithm).summary()
    return {"seed": seed, "algorithm": algorithm, "motion": motion, "outcome": s["outcome"],
            "sep": s["min_separation_m"], "goal_time": s.get("goal_time_s")}


def _urban(folder: Path, n: int, algorithm: str) -> None:
    """Structure at rest: free-space tests and rows against an urban campaign folder."""
    import tubeavoid.tracking.structure as structure_mod
    from tubeavoid.params import StructureParams
    from tubeavoid.scenario import load_scenario

    rows = {r["encounter_id"]: r for r in csv.DictReader(open(folder / "results.csv"))
            if r["algorithm"] == algorithm}
    tests: list[tuple[int, int]] = []
    count = structure_mod._free_count

    def counted(*args):
        out = count(*args)
        tests.append(out)
        return out

    structure_mod._free_count = counted
    sp = StructureParams()
    same = 0
    files = sorted((folder / "encounters").glob("enc-*.toml"))[:n]
    for f in files:
        s = simulate(load_scenario(f), algorithm=algorithm).summary()
        r = rows[f.stem]
        ok = (s["outcome"] == r["outcome"] and f"{s['min_separation_m']}" == r["min_separation_m"]
              and (s.get("goal_time_s") is None) == (r["goal_time_s"] == "")
              and (r["goal_time_s"] == "" or float(r["goal_time_s"]) == s["goal_time_s"]))
        same += ok
        print(f"{f.stem} {algorithm}: {s['outcome']}, min separation {s['min_separation_m']} m, "
              f"{'same as' if ok else 'DIFFERS from'} the folder's row", flush=True)
    structure_mod._free_count = count
    passed = sum(fr >= sp.motion_min_free_points and fr >= sp.motion_free_fraction * kn
                 for fr, kn in tests)
    print(f"\n{len(files)} encounters: {same} rows the same; {len(tests)} free-space tests "
          f"of structure clusters, most free points {max((a for a, _ in tests), default=0)}, "
          f"{passed} passed (registered)")


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} [{100 * lo:.1f}, {100 * hi:.1f}] %"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--algorithms", default="tube-safe,tube,vo")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--urban", type=Path, default=None,
                    help="an urban campaign folder: check structure at rest instead")
    args = ap.parse_args()
    algs = args.algorithms.split(",")
    if args.urban is not None:
        _urban(args.urban, args.n, algs[0])
        return
    jobs = [(args.seed + i, a, m) for i in range(args.n) for a in algs for m in (True, False)]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            rows = list(ex.map(_fly, jobs, chunksize=2))
    else:
        rows = [_fly(j) for j in jobs]
    by = {(r["seed"], r["algorithm"], r["motion"]): r for r in rows}
    print(f"{args.n} lorry encounters, seeds {args.seed}..{args.seed + args.n - 1}\n")
    print("| algorithm | structure motion | collisions | below 2 m | goal | median goal time |"
          " 5th pct min separation |")
    print("|---|---|---|---|---|---|---|")
    for a in algs:
        for m in (True, False):
            rs = [by[(args.seed + i, a, m)] for i in range(args.n)]
            col = sum(r["outcome"] == "collision" for r in rs)
            below = sum(r["sep"] < 2.0 for r in rs)
            goal = [r["goal_time"] for r in rs if r["outcome"] == "goal_reached"]
            p5 = float(np.percentile([r["sep"] for r in rs], 5))
            med = f"{np.median(goal):.2f} s" if goal else "-"
            print(f"| {a} | {'on' if m else 'off'} | {_rate(col, args.n)} | "
                  f"{_rate(below, args.n)} | {_rate(len(goal), args.n)} | {med} | {p5:.2f} m |")
    print("\nPaired (same encounter): collisions only with motion on / only with it off")
    for a in algs:
        on_only = off_only = 0
        for i in range(args.n):
            c_on = by[(args.seed + i, a, True)]["outcome"] == "collision"
            c_off = by[(args.seed + i, a, False)]["outcome"] == "collision"
            on_only += c_on and not c_off
            off_only += c_off and not c_on
        print(f"  {a}: {on_only} / {off_only}")


if __name__ == "__main__":
    main()
