"""Per-scan cost of structure motion: the same scans replayed with it on and off.

Records urban campaign encounter 0 (seed 2026) and the lorry of
``benchmarks/lorry.toml``, both flown by ``tube-safe`` (as ``bench_scan.py``
does), then replays every recording through :class:`tubeavoid.avoider.Avoider`
with ``[structure] track_motion`` on and off, interleaved, ``--repeat`` times
each. Per scan the least time over the repeats is kept; the table gives
median / p99 / max over the scans of the whole step and of
:meth:`StructureMotion.update` alone.

Usage::

    python benchmarks/bench_motion.py --repeat 3
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import bench_scan  # noqa: E402 - the recordings of bench_scan.py
from tubeavoid.avoider import Avoider  # noqa: E402
from tubeavoid.tracking.structure import StructureMotion  # noqa: E402
from tubeavoid.warmup import warm_kernels  # noqa: E402


def _replay(rec: dict, motion: bool, acc: list[float]) -> tuple[np.ndarray, np.ndarray]:
    p = rec["params"]
    p = dataclasses.replace(p, structure=dataclasses.replace(p.structure, track_motion=motion))
    av = Avoider(p, rec["algorithm"])
    total, stage = [], []
    for t, pts, pos, vel, goal, origin, ts, _ in rec["calls"]:
        acc[0] = 0.0
        t0 = time.perf_counter()
        av.step(t, pts, pos, vel, goal, origin, scan_time_s=ts)
        total.append(time.perf_counter() - t0)
        stage.append(acc[0])
    return np.array(total) * 1e3, np.array(stage) * 1e3


def _three(x: np.ndarray) -> str:
    return " / ".join(f"{v:.2f}" for v in (np.median(x), np.percentile(x, 99), x.max()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    recs = [bench_scan.record(name, "tube-safe") for name in ("urban-0", "lorry")]
    warm_kernels(("tube-safe",))
    acc = [0.0]
    saved = {name: getattr(StructureMotion, name) for name in ("measure", "commit")}

    def timer(fn):
        def timed(self, *a, **k):
            t0 = time.perf_counter()
            try:
                return fn(self, *a, **k)
            finally:
                acc[0] += time.perf_counter() - t0
        return timed

    for name, fn in saved.items():  # Avoider.step calls measure, then commit
        setattr(StructureMotion, name, timer(fn))
    print("\nper scan, ms: median / p99 / max (least of the repeats per scan)")
    print(f"{'recording':>10} {'motion':>6} | {'step':>22} | {'structure motion':>22}")
    for rec in recs:
        runs: dict[bool, list] = {True: [], False: []}
        for _ in range(args.repeat):
            for m in (True, False):
                runs[m].append(_replay(rec, m, acc))
        for m in (True, False):
            tot = np.min([r[0] for r in runs[m]], axis=0)
            st = np.min([r[1] for r in runs[m]], axis=0)
            print(f"{rec['scenario']:>10} {'on' if m else 'off':>6} | {_three(tot):>22}"
                  f" | {_three(st):>22}")
    for name, fn in saved.items():
        setattr(StructureMotion, name, fn)
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
