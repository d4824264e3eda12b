"""End of a campaign: ``summary.json``, the figures and ``report.md``."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tubeavoid.campaign.config import FAULT_SCENARIO_KEYS, REFERENCE, CampaignConfig
from tubeavoid.campaign.folder import manifest
from tubeavoid.campaign.stats import summarize

FIGURES = {
    "min_separation_cdf": "min_separation_cdf.png",
    "collision_rates": "collision_rates.png",
    "overheads": "overheads.png",
}
"""Figure name -> PNG file name in the campaign folder."""


def build_summary(config: CampaignConfig, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The ``summary.json`` document: per-algorithm statistics plus ``campaign``."""
    summary = summarize(rows, config.algorithms, config.params.tracking.safety_margin_m)
    n_enc = len({r["encounter_id"] for r in rows})
    errors = {a: sum(1 for r in rows if r["algorithm"] == a and r["outcome"] == "error")
              for a in (*config.algorithms, REFERENCE)}
    summary["campaign"] = {
        **manifest(config)["config"],
        "encounters_with_results": n_enc,
        "rows": len(rows),
        "reference_rows": sum(1 for r in rows if r["algorithm"] == REFERENCE),
        "error_rows": errors,
        "complete": (len(rows) == config.n * (len(config.algorithms) + 1)
                     and not any(errors.values())),
    }
    return summary


def write_figures(
    out_dir: Path, config: CampaignConfig, rows: Sequence[dict[str, Any]], summary: dict
) -> dict[str, str]:
    """Write the report figures into ``out_dir``; return name -> file name."""
    from tubeavoid.viz.campaign_plots import (
        plot_collision_rates,
        plot_min_separation_cdf,
        plot_overheads,
    )

    algs = list(config.algorithms)
    ok = [r for r in rows if r["outcome"] != "error"]
    min_sep = {a: [r["min_separation_m"] for r in ok if r["algorithm"] == a] for a in algs}
    params = config.params
    plot_min_separation_cdf(min_sep, out_dir / FIGURES["min_separation_cdf"],
                            params.tracking.safety_margin_m, params.vehicle.body_radius_m)
    plot_collision_rates(summary, algs, out_dir / FIGURES["collision_rates"])
    ref = {r["encounter_id"]: r for r in ok
           if r["algorithm"] == REFERENCE and r["outcome"] == "goal_reached"}
    t_over: dict[str, list[float]] = {a: [] for a in algs}
    p_over: dict[str, list[float]] = {a: [] for a in algs}
    for r in ok:
        base = ref.get(r["encounter_id"])
        if r["algorithm"] in t_over and r["outcome"] == "goal_reached" and base is not None:
            t_over[r["algorithm"]].append(r["goal_time_s"] - base["goal_time_s"])
            p_over[r["algorithm"]].append(r["path_length_m"] - base["path_length_m"])
    plot_overheads(t_over, p_over, out_dir / FIGURES["overheads"])
    return dict(FIGURES)


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def _ci(s: dict, key: str) -> str:
    value, ci = s.get(key), s.get(f"{key}_ci95")
    if value is None:
        return "–"
    return f"{value:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]"


def _incomplete(c: dict[str, Any]) -> str:
    failed = sum(c["error_rows"].values())
    if failed:
        return f" (INCOMPLETE: {failed} runs failed; rerun the same command to retry them)"
    return "" if c["complete"] else " (INCOMPLETE: some runs are missing)"


def render_report(config: CampaignConfig, summary: dict[str, Any],
                  rows: Sequence[dict[str, Any]]) -> str:
    """The Markdown text of ``report.md``."""
    algs = list(config.algorithms)
    params = config.params
    c = summary["campaign"]
    g, f = c["generator"], c["faults"]
    lines = [
        "# Encounter campaign",
        "",
        f"{config.n} encounters, seed {config.seed}, algorithms {', '.join(algs)}"
        f"{_incomplete(c)}.",
        f"Encounter classes: {', '.join(g['classes'])}; clear near-miss fraction "
        f"{g['clear_fraction']}; maneuvering fraction {g['maneuvering_fraction']}.",
        "Faults (scenario keys): "
        + ", ".join(f"{FAULT_SCENARIO_KEYS.get(k, k)} = {v}" for k, v in f.items()) + ".",
        "",
        "Every encounter is a scenario file in `encounters/`; rerun one alone with",
        "`tubeavoid run encounters/enc-00000.toml --algorithm tube --seed SEED`",
        "(the seed is in the file's notes and in `results.csv`).",
        "",
        "## Results",
        "",
        "| | " + " | ".join(algs) + " |",
        "|---|" + "---|" * len(algs),
    ]
    table = [
        ("runs", lambda s: _fmt(s["n"])),
        ("collision rate [95% CI]", lambda s: _ci(s, "collision_rate")),
        ("separation < safety margin", lambda s: _ci(s, "margin_violation_rate")),
        ("goal reached", lambda s: _ci(s, "goal_reached_rate")),
        ("min separation median (m)", lambda s: _fmt(s["min_separation_m"]["median"])),
        ("min separation 5th pct (m)", lambda s: _fmt(s["min_separation_m"]["p05"])),
        ("time overhead median (s)", lambda s: _fmt(s["time_overhead_s"]["median"])),
        ("time overhead 95th pct (s)", lambda s: _fmt(s["time_overhead_s"]["p95"])),
        ("path overhead median (m)", lambda s: _fmt(s["path_overhead_m"]["median"])),
        ("nuisance rate [95% CI]", lambda s: _ci(s, "nuisance_rate")
         + f" (n={s['nuisance_n']})"),
        ("max tilt median (deg)", lambda s: _fmt(s["max_tilt_deg"]["median"], 1)),
        ("run errors", lambda s: _fmt(s["errors"])),
    ]
    for label, fn in table:
        lines.append(f"| {label} | " + " | ".join(fn(summary[a]) for a in algs) + " |")
    classes = []
    for a in algs:
        classes += [k for k in summary[a]["by_class"] if k not in classes]
    lines += ["", "### Separation below the safety margin by encounter class", "",
              "| class | " + " | ".join(algs) + " |", "|---|" + "---|" * len(algs)]
    for cls in classes:
        cells = []
        for a in algs:
            s = summary[a]["by_class"].get(cls)
            cells.append(f"{_ci(s, 'margin_violation_rate')} (n={s['n']})" if s else "–")
        lines.append(f"| {cls} | " + " | ".join(cells) + " |")
    lines += ["", "### Collision rate by encounter class", "",
              "| class | " + " | ".join(algs) + " |", "|---|" + "---|" * len(algs)]
    for cls in classes:
        cells = []
        for a in algs:
            s = summary[a]["by_class"].get(cls)
            cells.append(f"{_ci(s, 'collision_rate')} (n={s['n']})" if s else "–")
        lines.append(f"| {cls} | " + " | ".join(cells) + " |")
    for name in ("collision_course", "clear"):
        cells = []
        for a in algs:
            s = summary[a]["by_design"][name]
            cells.append(f"{_ci(s, 'collision_rate')} (n={s['n']})")
        lines.append(f"| *designed {name.replace('_', ' ')}* | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"![collision rates]({FIGURES['collision_rates']})",
        "",
        f"![minimum separation]({FIGURES['min_separation_cdf']})",
        "",
        f"![overheads]({FIGURES['overheads']})",
        "",
    ]
    if summary["paired"]:
        lines += ["### Paired outcomes (same encounters)", "",
                  "Per pair: the encounters that only one of the two fails, by collision "
                  "and by separation below the safety margin.", "",
                  "| pair | only A collided | only B collided | both | only A below margin "
                  "| only B below margin | both below margin | n |",
                  "|---|---|---|---|---|---|---|---|"]
        for pair, p in summary["paired"].items():
            a, b = pair.split("_vs_")
            lines.append(
                f"| {a} (A) vs {b} (B) | {p[f'only_{a}_collided']} | "
                f"{p[f'only_{b}_collided']} | {p['both_collided']} | "
                f"{p.get(f'only_{a}_below_margin', '–')} | "
                f"{p.get(f'only_{b}_below_margin', '–')} | {p.get('both_below_margin', '–')} "
                f"| {p['n']} |"
            )
        lines.append("")
        for pair, p in summary["paired"].items():
            a, b = pair.split("_vs_")
            if "none" in (a, b):
                continue
            for x in (a, b):
                ids = p.get(f"only_{x}_collided_ids", [])
                if ids:
                    more = f" and {len(ids) - 20} more" if len(ids) > 20 else ""
                    lines.append(f"- only {x} collided ({a} vs {b}): "
                                 + ", ".join(ids[:20]) + more)
        lines.append("")
    gc = summary["generator_check"]
    if gc["collision_courses_flown_by_none"]:
        lines += [
            "### Generator check",
            "",
            f"Of {gc['collision_courses_flown_by_none']} designed collision courses flown "
            f"without avoidance, {gc['none_collided']} collided "
            f"({_ci(gc, 'none_collision_rate')}).",
        ]
        if gc["none_not_collided"]:
            lines.append("Not collided: " + ", ".join(gc["none_not_collided"][:20]) + ".")
        lines.append("")
    worst = sorted(
        (r for r in rows if r["algorithm"] in algs and r["outcome"] == "collision"),
        key=lambda r: (r["algorithm"], r["encounter_id"]),
    )
    if worst and any(a != "none" for a in algs):
        lines += ["### Collisions with avoidance", ""]
        for a in algs:
            if a == "none":
                continue
            ids = [r["encounter_id"] for r in worst if r["algorithm"] == a]
            if ids:
                more = f" and {len(ids) - 30} more" if len(ids) > 30 else ""
                lines.append(f"- {a}: " + ", ".join(ids[:30]) + more)
        lines.append("")
    d = summary["definitions"]
    lines += [
        "## Definitions",
        "",
        f"- Collision: {d['collision']} ({params.vehicle.body_radius_m:g} m); the run stops "
        "there.",
        f"- Margin violation: {d['margin_violation']}.",
        f"- Overheads: goal time and path length minus those of the {d['overhead_baseline']}, "
        "over runs that reached the goal.",
        f"- Nuisance rate: among encounters that would have passed clear ({d['nuisance_basis']}), "
        f"the fraction of runs with a maneuver, i.e. {d['maneuver']}.",
        f"- Intervals: {d['confidence']}.",
        f"- Encounter design (kinematic straight flight, {g['straight_accel_mps2']:g} m/s^2 to "
        f"{params.control.cruise_speed_mps:g} m/s): collision "
        "courses put the obstacle centre within half its radius of the straight-flight "
        "position at the planned crossing; clear encounters pass "
        f"{g['clear_separation_m'][0]}-{g['clear_separation_m'][1]} m from it. Each obstacle "
        f"starts outside the {params.sensor.range_m:g} m sensor range and enters it at least "
        f"{g['min_warning_s']} s before its planned crossing (multi-threat: the first obstacle "
        "collides, the others come within the safety margin).",
        "",
    ]
    return "\n".join(lines)


def finalize(
    out_dir: str | Path, config: CampaignConfig, rows: Sequence[dict[str, Any]],
    figures: bool = True, replays: bool = False,
) -> dict[str, Any]:
    """Write ``summary.json``, the figures and ``report.md``; return the summary.

    With ``replays``, the failed and closest encounters of each algorithm are
    flown again and written as 3-D replays that the report links
    (:mod:`tubeavoid.campaign.replays`).
    """
    out = Path(out_dir)
    summary = build_summary(config, rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if figures:
        write_figures(out, config, rows, summary)
    links = []
    if replays:
        from tubeavoid.campaign.replays import write_campaign_replays

        links = write_campaign_replays(out, rows, config.algorithms)
    text = render_report(config, summary, rows)
    if links:
        text += "\n## Replays (3-D, open in a browser)\n\n" + "\n".join(
            f"- {lk.algorithm}, {lk.encounter_id} ({lk.reason}, min separation "
            f"{lk.min_separation_m:.2f} m): [{lk.href}]({lk.href})" for lk in links
        ) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    return summary
