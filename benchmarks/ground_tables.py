"""Campaign encounters flown over a ground against the same encounters without it.

Run: ``python benchmarks/ground_tables.py GROUND_FOLDER BASE_FOLDER [BASE_FOLDER ...]
[--subset all|clear|reach]``.

``GROUND_FOLDER`` is a campaign flown with ``--ground-z`` (issue 17); the base
folders are campaigns of the same seed and sensing without it, merged as
``safety_tables.py`` merges folders (the same encounters in each, identical
rows for an algorithm in several); they may hold more encounters than the
ground folder, whose encounters alone are compared.
The ground option changes nothing else in an encounter, but the generator
does not check the encounters' spheres against the ground, so in many a
sphere reaches into it (a ``vertical`` one from below rises out of it). The
subsets:

* ``clear``: no sphere reaches the ground (centre depth plus radius beyond the
  ground's) at any 0.05 s sample while the vehicle flies, i.e. until the last
  run of the encounter ends (the physically possible encounters);
* ``reach``: the others; ``all``: every encounter.

Prints the table of :func:`tubeavoid.campaign.stats.summarize` per algorithm
with and without the ground (95 % Wilson intervals), then the paired counts
per algorithm: encounters where it collided, missed the goal or fell below
the 2 m margin only with the ground, or only without it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from safety_tables import _ORDER, _pct, merged_rows  # noqa: E402
from tubeavoid.campaign.results import read_results  # noqa: E402
from tubeavoid.campaign.stats import summarize  # noqa: E402
from tubeavoid.scenario import load_scenario  # noqa: E402

_MARGIN_M = 2.0


def sphere_reaches_ground(folder: Path, rows: list[dict]) -> dict[str, bool]:
    """Per encounter id: does a sphere reach into the ground while the vehicle flies?"""
    t_end: dict[str, float] = {}
    for r in rows:
        if r["algorithm"] not in ("none", "straight") and r["sim_time_s"] is not None:
            t_end[r["encounter_id"]] = max(t_end.get(r["encounter_id"], 0.0), r["sim_time_s"])
    out = {}
    for i, te in t_end.items():
        sc = load_scenario(str(folder / "encounters" / f"{i}.toml"))
        if sc.ground is None:
            sys.exit(f"{folder}: encounter {i} has no ground")
        t = np.arange(0.0, te + 1e-9, 0.05)
        out[i] = any(
            bool(np.any(ob.positions(t)[:, 2] + ob.radius > sc.ground.ground_z_m))
            for ob in sc.obstacles
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ground", type=Path)
    ap.add_argument("base", nargs="+", type=Path)
    ap.add_argument("--subset", choices=("all", "clear", "reach"), default="all")
    args = ap.parse_args()
    g_all = read_results(args.ground / "results.csv")
    reach = sphere_reaches_ground(args.ground, g_all)
    ids = {i for i, hit in reach.items() if args.subset == "all" or hit == (args.subset == "reach")}
    g = [r for r in g_all if r["encounter_id"] in ids]
    base = [r for r in merged_rows(args.base) if r["encounter_id"] in ids]
    algs = [a for a in _ORDER if any(r["algorithm"] == a for r in g)
            and any(r["algorithm"] == a for r in base)]  # fmt: skip
    sg, sb = summarize(g, algorithms=algs), summarize(base, algorithms=algs)
    print(f"subset {args.subset}: {len(ids)} of {len(reach)} encounters (a sphere reaches "
          f"into the ground while the vehicle flies in {sum(reach.values())}); "
          "95% Wilson intervals\n")  # fmt: skip
    print("| algorithm | ground | collisions | below 2 m margin | min sep p5 (m) | "
          "goal reached | time overhead median (s) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for a in algs:
        for label, s in (("none", sb), ("yes", sg)):
            x = s[a]
            ov = x["time_overhead_s"]["median"]
            print(f"| {a} | {label} | {x['collisions']}/{x['n']} "
                  f"({_pct(x, 'collision_rate')}) | {_pct(x, 'margin_violation_rate')} | "
                  f"{x['min_separation_m']['p05']:.2f} | {_pct(x, 'goal_reached_rate')} | "
                  f"{'–' if ov is None else f'{ov:.2f}'} |")  # fmt: skip
    by_g = {(r["encounter_id"], r["algorithm"]): r for r in g}
    by_b = {(r["encounter_id"], r["algorithm"]): r for r in base}
    print("\nPaired, same encounter and algorithm: with the ground against without\n")
    print("| algorithm | collided only with ground | only without | goal missed only with "
          "ground | only without | below margin only with ground | only without |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for a in algs:
        counts = [0] * 6
        for i in sorted(ids):
            rg, rb = by_g.get((i, a)), by_b.get((i, a))
            if rg is None or rb is None:
                continue
            pairs = (
                (rg["collided"], rb["collided"]),
                (rg["outcome"] != "goal_reached", rb["outcome"] != "goal_reached"),
                (rg["min_separation_m"] < _MARGIN_M, rb["min_separation_m"] < _MARGIN_M),
            )
            for k, (with_g, without) in enumerate(pairs):
                counts[2 * k] += with_g and not without
                counts[2 * k + 1] += without and not with_g
        print("| " + a + " | " + " | ".join(str(c) for c in counts) + " |")


if __name__ == "__main__":
    main()
