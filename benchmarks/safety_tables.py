"""Markdown tables of several campaign folders flown on the same encounters.

Run: ``python benchmarks/safety_tables.py FOLDER [FOLDER ...] [--against tube-safe]``.

Campaigns of the same ``--n`` and ``--seed`` (and the same fault options) fly
the same encounters with the same seeds, so algorithms run in separate folders
can be compared row by row. This reads every folder's ``results.csv``, checks
that the folders agree on the encounters (the same ids, and identical rows for
an algorithm present in more than one folder, wall time excluded), merges them,
and prints with :func:`tubeavoid.campaign.stats.summarize`:

* one row per algorithm: collisions, runs below the safety margin, minimum
  separation 5th percentile, goal rate (95 % Wilson intervals), median time
  overhead over the straight flight, nuisance rate;
* the paired counts of ``--against`` versus every other algorithm: encounters
  where only one of the two collided, or only one fell below the margin.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tubeavoid.campaign.results import read_results
from tubeavoid.campaign.stats import summarize

_ORDER = ("tube", "tube-safe", "cone", "vo", "orca", "none")


def merged_rows(folders: list[Path]) -> list[dict]:
    """Rows of every folder's results.csv, one per (encounter, algorithm)."""
    seen: dict[tuple[str, str], dict] = {}
    ids: set[str] | None = None
    for folder in folders:
        rows = read_results(folder / "results.csv")
        own = {r["encounter_id"] for r in rows}
        if ids is not None and own != ids:
            sys.exit(f"{folder}: not the same encounters as the first folder")
        ids = own
        for r in rows:
            key = (r["encounter_id"], r["algorithm"])
            old = seen.get(key)
            if old is None:
                seen[key] = r
            elif {k: v for k, v in old.items() if k != "wall_time_s"} != {
                k: v for k, v in r.items() if k != "wall_time_s"
            }:
                sys.exit(f"{folder}: row {key} differs from an earlier folder's")
    return list(seen.values())


def _pct(s: dict, key: str) -> str:
    if s.get(key) is None:  # no runs of that kind (e.g. no clear encounters)
        return "–"
    lo, hi = s[f"{key}_ci95"]
    return f"{100 * s[key]:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--against", default="tube-safe")
    args = ap.parse_args()
    rows = merged_rows(args.folders)
    present = {r["algorithm"] for r in rows}
    algs = [a for a in _ORDER if a in present]
    s = summarize(rows, algorithms=algs)
    n_enc = len({r["encounter_id"] for r in rows})
    print(f"{n_enc} encounters; 95% Wilson intervals\n")
    print("| algorithm | collisions | below 2 m margin | min sep p5 (m) | goal reached | "
          "time overhead median (s) | nuisance |")
    print("|---|---|---|---|---|---|---|")
    for a in algs:
        x = s[a]
        nuisance = f"{_pct(x, 'nuisance_rate')} of {x['nuisance_n']}" if x["nuisance_n"] else "–"
        print(f"| {a} | {x['collisions']}/{x['n']} ({_pct(x, 'collision_rate')}) | "
              f"{_pct(x, 'margin_violation_rate')} | {x['min_separation_m']['p05']:.2f} | "
              f"{_pct(x, 'goal_reached_rate')} | {x['time_overhead_s']['median']:.2f} | "
              f"{nuisance} |")
    me = args.against
    if me not in algs:
        return
    print(f"\nPaired, same encounters: {me} against each")
    print(f"\n| other | only {me} collided | only other collided | both collided | "
          f"only {me} below margin | only other below margin | both below margin |")
    print("|---|---|---|---|---|---|---|")
    for other in algs:
        if other == me:
            continue
        key = f"{me}_vs_{other}" if f"{me}_vs_{other}" in s["paired"] else f"{other}_vs_{me}"
        p = s["paired"][key]
        ids = p[f"only_{me}_collided_ids"]
        print(f"| {other} | {p[f'only_{me}_collided']}"
              f"{' (' + ', '.join(ids) + ')' if ids else ''} | {p[f'only_{other}_collided']} | "
              f"{p['both_collided']} | {p[f'only_{me}_below_margin']} | "
              f"{p[f'only_{other}_below_margin']} | {p['both_below_margin']} |")


if __name__ == "__main__":
    main()
