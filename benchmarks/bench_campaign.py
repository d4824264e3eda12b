"""Campaign throughput: encounters per minute with every worker busy.

Runs a small real campaign (tube, cone, none and the straight reference per
encounter) in a temporary folder with a local process pool, and prints the
generator's speed, the runner's throughput, the mean cost of one run per
algorithm and the projected time of a 1000-encounter campaign.

    python benchmarks/bench_campaign.py [--n 12] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from tubeavoid.campaign.config import CampaignConfig
from tubeavoid.campaign.generator import generate_encounters
from tubeavoid.campaign.report import finalize
from tubeavoid.campaign.runner import run_campaign


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=12, help="encounters in the timed campaign")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--algorithms", default="tube,cone,none")
    args = ap.parse_args()
    algorithms = tuple(args.algorithms.split(","))

    t0 = time.perf_counter()
    generate_encounters(200, args.seed + 1)
    gen_s = time.perf_counter() - t0

    config = CampaignConfig(n=args.n, seed=args.seed, algorithms=algorithms)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "campaign"
        t0 = time.perf_counter()
        run = run_campaign(config, out, workers=args.workers)
        run_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        summary = finalize(out, config, run.rows)
        report_s = time.perf_counter() - t0

    n_runs = len(run.rows)
    enc_per_min = args.n / run_s * 60.0
    per_alg = {}
    for alg in (*algorithms, "straight"):
        walls = [r["wall_time_s"] for r in run.rows if r["algorithm"] == alg]
        sims = [r["sim_time_s"] for r in run.rows if r["algorithm"] == alg and r["sim_time_s"]]
        per_alg[alg] = (statistics.fmean(walls), statistics.fmean(sims) if sims else float("nan"))
    # runs, plus generating the 1000 encounters in the parent process
    est_1000_min = 1000.0 / enc_per_min + gen_s / 200 * 1000 / 60.0

    print(f"campaign benchmark: {args.n} encounters x ({', '.join(algorithms)} + straight), "
          f"{args.workers} workers, {os.cpu_count()} cores")
    print(f"{'figure':<46} {'value':>12}")
    print(f"{'-' * 46} {'-' * 12}")
    print(f"{'generator: encounters per second':<46} {200 / gen_s:>12.1f}")
    print(f"{'runs (rows)':<46} {n_runs:>12d}")
    print(f"{'campaign wall time (s)':<46} {run_s:>12.1f}")
    print(f"{'runs per minute':<46} {n_runs / run_s * 60:>12.1f}")
    print(f"{'encounters per minute (all algorithms)':<46} {enc_per_min:>12.2f}")
    for alg, (wall, sim) in per_alg.items():
        label = f"mean wall per run, {alg} (s) [sim {sim:.1f} s]"
        print(f"{label:<46} {wall:>12.3f}")
    print(f"{'summary + figures + report (s)':<46} {report_s:>12.1f}")
    print(f"{'projected 1000-encounter campaign (min)':<46} {est_1000_min:>12.1f}")
    col = {a: summary[a]["collision_rate"] for a in algorithms}
    print("collision rates in this sample: "
          + ", ".join(f"{a} {v:.2f}" for a, v in col.items()))


if __name__ == "__main__":
    main()
