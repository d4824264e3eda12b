"""Per-scan latency of the onboard pipeline on the simulator's own scans (issue 15).

Run: ``python benchmarks/bench_scan.py [--repeat 5] [--save F | --load F] [--no-anchors]``.

1. Record. The packaged Sim I and Sim II scenarios are flown once each with
   ``tube`` and ``tube-safe``, and Sim II once flown straight (``none``: the
   vehicle meets the obstacle, up to ~45k returns at contact). With ground
   returns (issue 17), ``tube-safe`` flies Sim II over a flat ground 5 m below
   the start, the first urban campaign encounter and a lorry driving across
   the path (``benchmarks/lorry.toml``: structure motion) (``FLIGHTS``). Every call of
   :meth:`tubeavoid.avoider.Avoider.step` is captured with its arguments (the
   scan's points, the vehicle state, the goal, the sensor origin and scan
   time) and the setpoint the simulator flew. ``--save F`` writes the
   recordings to a pickle, ``--load F`` replays a saved one (so that two
   versions of the code can be timed on identical scans).
2. Replay. Each recording is replayed ``--repeat`` times through a fresh
   ``Avoider`` with the scenario's parameters: the closed-loop flights
   through their own law, the straight flight through ``tube`` and
   ``tube-safe``. The setpoints of a closed-loop replay must equal the
   simulator's exactly (checked, bit for bit); the straight replays must give
   the same setpoints on every repeat.
3. Time. Each step is timed (wall clock, ``perf_counter``), and so are its
   stages, by wrapping the functions the pipeline calls:

   * ``ground``: :func:`~tubeavoid.perception.ground.segment_ground` of the
     scan (its RANSAC runs on every scan, with or without a ground);
   * ``cluster``: :func:`~tubeavoid.perception.cluster_points` of the scan;
   * ``fits``: the bounding-sphere fits (perception's and the tracker's
     refits of split clouds);
   * ``split``: the cut of static structure (poles, walls, resting
     spheres) into parts of bounded radius and their spheres;
   * ``assoc``: :func:`~tubeavoid.tracking.association.associate` (including
     its re-clustering of leftover points);
   * ``guide``: the guidance law;
   * ``other``: the rest of the step (input checks, fragment merging, the
     Kalman filters, track snapshots, prediction of the estimates).

   Per scan the repeat with the least total is kept, with its stage split
   (the machine is shared: the best is the figure least disturbed by other
   load), then the median, p99 and max over the scans are printed, with the
   point count of the largest scan and of the slowest one.
4. Anchors (optional, ``bench`` extra): the largest scan of each recording is
   clustered by the anchors of ``benchmarks/bench_clustering.py`` (scipy
   single linkage up to 10k points, cKDTree + connected components, sklearn
   DBSCAN(min_samples=1), Open3D), each checked for the same partition; a
   missing one is skipped with the reason, and the neighbour-list anchors are
   skipped above 30 million pairs within the cutoff (as in bench_clustering).

Goals (issue 15, this 2-core machine): max <= 10 ms on the Sim II straight
replay; p99 <= 3 ms on the closed-loop flights, for ``tube`` and ``tube-safe``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import sys
import time
from pathlib import Path

import numpy as np

import tubeavoid.perception.pipeline as pipeline_mod
import tubeavoid.sim.loop as loop_mod
import tubeavoid.tracking.manager as manager_mod
from tubeavoid.avoider import Avoider
from tubeavoid.campaign.config import GeneratorConfig
from tubeavoid.campaign.generator import generate_encounters
from tubeavoid.scenario import Scenario, load_scenario
from tubeavoid.sim import simulate
from tubeavoid.tracking.structure import StructureMotion
from tubeavoid.warmup import warm_kernels
from tubeavoid.world import GroundPlane

FLIGHTS = (
    ("sim1", "tube"),
    ("sim1", "tube-safe"),
    ("sim2", "tube"),
    ("sim2", "tube-safe"),
    ("sim2", "none"),
    ("sim2-ground", "tube-safe"),
    ("urban-0", "tube-safe"),
    ("lorry", "tube-safe"),
)
"""Recordings: the packaged scenarios, Sim II over a flat ground 5 m below the
start (``sim2-ground``, issue 17: ground returns in every scan) and encounter 0
of the urban campaign class (seed 2026: ground 3.4 m below, two poles, a wall
and a building, one moving sphere), and a 10 m lorry driving across the path
at 4 m/s (``benchmarks/lorry.toml``: its motion is registered every scan)."""
STAGES = ("ground", "cluster", "fits", "split", "motion", "assoc", "guide")
GOAL_STRAIGHT_MAX_MS = 10.0
GOAL_CLOSED_P99_MS = 3.0
SCENE_P99_BUDGET_MS = 10.0
"""Per-scan p99 budget of the scene flights (ground, structure), ms: no goal of
issue 15 (whose 3 ms are the paper's flights), but the 50 ms scan period on a
flight computer 5 times slower than this machine."""


# --- recording -----------------------------------------------------------------


def _scenario(name: str) -> Scenario:
    """A recording's scenario (``FLIGHTS``)."""
    if name == "sim2-ground":
        base = load_scenario("sim2")
        ground = GroundPlane(float(base.uav_position[2]) + 5.0)
        return dataclasses.replace(base, name=name, statics=(ground,))
    if name == "urban-0":
        cfg = GeneratorConfig(classes=("urban",))
        return generate_encounters(1, 2026, cfg)[0].scenario()
    if name == "lorry":
        return load_scenario(str(Path(__file__).parent / "lorry.toml"))
    return load_scenario(name)


def record(name: str, algorithm: str) -> dict:
    """Fly one scenario and capture every Avoider.step call and its setpoint."""
    calls: list[tuple] = []

    class Recorder(Avoider):
        def step(self, time_s, points, uav_position, uav_velocity, goal, sensor_origin=None,
                 *, scan_time_s=None):  # fmt: skip
            out = super().step(
                time_s, points, uav_position, uav_velocity, goal, sensor_origin,
                scan_time_s=scan_time_s,
            )  # fmt: skip
            calls.append((
                time_s,
                None if points is None else np.array(points, dtype=np.float64),
                np.array(uav_position, dtype=np.float64),
                np.array(uav_velocity, dtype=np.float64),
                np.array(goal, dtype=np.float64),
                None if sensor_origin is None else np.array(sensor_origin, dtype=np.float64),
                scan_time_s,
                out.setpoint.copy(),
            ))  # fmt: skip
            return out

    scen = _scenario(name)
    saved = loop_mod.Avoider
    loop_mod.Avoider = Recorder
    try:
        run = simulate(scen, algorithm)
    finally:
        loop_mod.Avoider = saved
    return {"scenario": name, "algorithm": algorithm, "params": scen.params,
            "outcome": run.outcome, "calls": calls}  # fmt: skip


# --- instrumented replay --------------------------------------------------------


class _Stages:
    """Wraps the pipeline's stage functions to accumulate their wall time per step."""

    def __init__(self) -> None:
        self.acc = dict.fromkeys(STAGES, 0.0)
        self._saved: list[tuple] = []

    def _wrap(self, module, attr: str, stage: str) -> None:
        fn = getattr(module, attr)
        acc = self.acc
        clock = time.perf_counter

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                acc[stage] += clock() - t0

        self._saved.append((module, attr, fn))
        setattr(module, attr, timed)

    def __enter__(self) -> _Stages:
        self._wrap(pipeline_mod, "segment_ground", "ground")
        self._wrap(pipeline_mod, "_split_structure", "split")
        self._wrap(pipeline_mod, "_part_sphere", "split")
        self._wrap(pipeline_mod, "cluster_points", "cluster")
        self._wrap(pipeline_mod, "_grouped_spheres", "fits")
        self._wrap(manager_mod, "associate", "assoc")
        self._wrap(StructureMotion, "measure", "motion")  # Avoider.step: measure, commit
        self._wrap(StructureMotion, "commit", "motion")
        return self

    def __exit__(self, *exc) -> None:
        for module, attr, fn in reversed(self._saved):
            setattr(module, attr, fn)
        self._saved.clear()

    def wrap_guide(self, av: Avoider) -> None:
        if av._guide is None:
            return
        fn, acc, clock = av._guide, self.acc, time.perf_counter

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                acc["guide"] += clock() - t0

        av._guide = timed

    def take(self) -> list[float]:
        out = [self.acc[s] for s in STAGES]
        for s in STAGES:
            self.acc[s] = 0.0
        return out


def replay(rec: dict, algorithm: str, repeat: int):
    """Per-step times of the repeat with the least total, (S, 1 + len(STAGES))
    s: total, stages; the setpoints of the last repeat; whether all repeats
    gave the same ones."""
    calls = rec["calls"]
    best = np.full((len(calls), 1 + len(STAGES)), np.inf)
    setpoints, stable = None, True
    clock = time.perf_counter
    for _ in range(repeat):
        av = Avoider(rec["params"], algorithm)
        sps = np.empty((len(calls), 3))
        times = np.empty_like(best)
        with _Stages() as st:
            st.wrap_guide(av)
            for i, (t, pts, pos, vel, goal, origin, ts, _) in enumerate(calls):
                t0 = clock()
                out = av.step(t, pts, pos, vel, goal, origin, scan_time_s=ts)
                times[i, 0] = clock() - t0
                times[i, 1:] = st.take()
                sps[i] = out.setpoint
        if setpoints is not None and not np.array_equal(setpoints, sps):
            stable = False
        setpoints = sps
        # Per scan, the repeat with the least total, with its own stage split
        # (taking each stage's own minimum would push the noise into "other").
        faster = times[:, 0] < best[:, 0]
        best[faster] = times[faster]
    return best, setpoints, stable


# --- anchors ---------------------------------------------------------------------


def anchor_table(recs: list[dict]) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    try:
        import bench_clustering as bc
    except Exception as exc:  # noqa: BLE001 - optional part: any import failure skips it
        print(f"\nclustering anchors skipped: {type(exc).__name__}: {exc}")
        return
    from tubeavoid.perception import cluster_points

    anchors, missing = bc._anchors()
    print("\nclustering anchors on the largest scan of each recording (best ms; "
          "'x' = anchor / cluster_points; '=' same partition)")  # fmt: skip
    for a, why in missing.items():
        print(f"  anchor {a} skipped (install the 'bench' extra): {why}")
    seen = set()
    head = f"{'recording':>16} {'N':>6} {'pairs':>10} {'ours':>8}"
    for a in anchors:
        head += f" {a:>17}"
    print(head)
    for rec in recs:
        pts = max((c[1] for c in rec["calls"] if c[1] is not None), key=len)
        key = (pts.shape[0], float(pts.sum()))
        if key in seen or pts.shape[0] == 0:
            continue
        seen.add(key)
        tree = bc.cKDTree(pts)
        n_pairs = (tree.count_neighbors(tree, bc.CUTOFF) - pts.shape[0]) // 2
        ours = cluster_points(pts, bc.CUTOFF)
        t_ours = bc.best_ms(lambda p=pts: cluster_points(p, bc.CUTOFF))
        label = rec["scenario"] + "/" + rec["algorithm"]
        row = f"{label:>16} {pts.shape[0]:6d} {n_pairs:10d} {t_ours:8.2f}"
        for a, fn in anchors.items():
            if (a == "scipy" and pts.shape[0] > bc.SCIPY_MAX_N) or (
                a != "scipy" and n_pairs > bc.PAIRS_MAX
            ):
                row += f" {'skip':>17}"
                continue
            same = bc.same_partition(fn(pts), ours)
            t = bc.best_ms(lambda p=pts, fn=fn: fn(p), budget_s=0.2, max_repeat=5)
            row += f" {t:8.2f} {t / t_ours:6.1f}x {'=' if same else '!'}"
        print(row, flush=True)


# --- main ------------------------------------------------------------------------


def _stats(x: np.ndarray) -> tuple[float, float, float]:
    return float(np.median(x)), float(np.percentile(x, 99)), float(x.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="replays per recording (best kept)")
    ap.add_argument("--save", default=None, help="write the recordings to this pickle")
    ap.add_argument("--load", default=None, help="replay recordings from this pickle")
    ap.add_argument("--no-anchors", action="store_true", help="skip the clustering anchors")
    args = ap.parse_args()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    if args.load:
        with open(args.load, "rb") as f:
            recs = pickle.load(f)
        print(f"recordings loaded from {args.load}")
    else:
        recs = []
        for name, alg in FLIGHTS:
            t0 = time.perf_counter()
            recs.append(record(name, alg))
            r = recs[-1]
            print(f"recorded {name}/{alg}: {len(r['calls'])} steps, {r['outcome']}, "
                  f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
        if args.save:
            with open(args.save, "wb") as f:
                pickle.dump(recs, f)
            print(f"recordings saved to {args.save}")

    # Compile/warm every code path once before timing (warm_kernels also
    # reaches the structure-motion kernels, which a recording's first 40
    # scans may not).
    warm_kernels(("tube", "tube-safe"))
    warm = recs[-1]
    for alg in ("tube", "tube-safe"):
        av = Avoider(warm["params"], alg)
        for t, pts, pos, vel, goal, origin, ts, _ in warm["calls"][:40]:
            av.step(t, pts, pos, vel, goal, origin, scan_time_s=ts)

    print(f"\nper-scan wall time, ms: best of {args.repeat} replays per scan (its stage "
          "split), then median / p99 / max over the scans")  # fmt: skip
    head = (f"{'scans':>10} {'replay':>9} {'steps':>6} {'max N':>6} {'N@slow':>6} "
            f"{'setpoints':>10} | {'total med':>9} {'p99':>6} {'max':>6} |")  # fmt: skip
    for s in STAGES + ("other",):
        head += f" {s + ' med/p99/max':>20}"
    print(head)
    verdicts = []
    for rec in recs:
        replays = ("tube", "tube-safe") if rec["algorithm"] == "none" else (rec["algorithm"],)
        n_pts = np.array([0 if c[1] is None else c[1].shape[0] for c in rec["calls"]])
        flown = np.array([c[7] for c in rec["calls"]])
        for alg in replays:
            times, sps, stable = replay(rec, alg, args.repeat)
            if rec["algorithm"] == alg:
                check = "equal" if np.array_equal(sps, flown) else "DIFFER"
                if not stable:
                    check = "UNSTABLE"
            else:
                check = "stable" if stable else "UNSTABLE"
            ms = times * 1e3
            med, p99, mx = _stats(ms[:, 0])
            row = (f"{rec['scenario'] + '/' + rec['algorithm']:>10} {alg:>9} {len(ms):6d} "
                   f"{n_pts.max():6d} {n_pts[int(np.argmax(ms[:, 0]))]:6d} {check:>10} | "
                   f"{med:9.3f} {p99:6.2f} {mx:6.2f} |")  # fmt: skip
            other = ms[:, 0] - ms[:, 1:].sum(axis=1)
            for col in [ms[:, 1 + k] for k in range(len(STAGES))] + [other]:
                a, b, c = _stats(col)
                row += f" {a:6.3f}/{b:6.2f}/{c:6.2f}"
            print(row, flush=True)
            if rec["algorithm"] == "none":
                verdicts.append((f"max on {rec['scenario']} straight, {alg}", mx,
                                 GOAL_STRAIGHT_MAX_MS, "goal"))  # fmt: skip
            elif rec["scenario"] in ("sim1", "sim2"):
                verdicts.append((f"p99 on {rec['scenario']} closed loop, {alg}", p99,
                                 GOAL_CLOSED_P99_MS, "goal"))  # fmt: skip
            else:
                verdicts.append((f"p99 on {rec['scenario']} closed loop, {alg}", p99,
                                 SCENE_P99_BUDGET_MS, "budget"))  # fmt: skip
            if rec["algorithm"] == "none":
                big = int(np.argmax(n_pts))
                split = ", ".join(f"{s} {ms[big, 1 + k]:.2f}" for k, s in enumerate(STAGES))
                split += f", other {other[big]:.2f}"
                print(f"{'':>10} largest scan ({n_pts[big]} points): total "
                      f"{ms[big, 0]:.2f} ms ({split})")  # fmt: skip
    print("\ngoals (issue 15: the paper's flights) and budgets (scenes: the 50 ms scan "
          "period on a flight computer 5 times slower):")
    for label, value, goal, kind in verdicts:
        print(f"  {label:<40} {value:6.2f} ms  ({kind} <= {goal:g} ms: "
              f"{'met' if value <= goal else 'NOT met'})")  # fmt: skip
    if not args.no_anchors:
        anchor_table(recs)
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
