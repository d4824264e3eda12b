"""Campaign statistics: rates with Wilson intervals, distributions, overheads, nuisance.

Definitions (per algorithm, over its rows without a run error):

``collision_rate``
    fraction of runs that ended in a collision (separation below the body
    radius, ``VehicleParams.body_radius_m``), with a 95 % Wilson score interval.
``margin_violation_rate``
    fraction whose minimum separation (vehicle centre to obstacle surface)
    fell below the safety margin (``TrackingParams.safety_margin_m`` of the
    campaign's encounters); collisions included.
``goal_reached_rate``
    fraction that reached the goal within the time limit.
``min_separation_m``
    distribution of the per-run minimum separation, m.
``time_overhead_s`` / ``path_overhead_m``
    goal time and path length minus those of the same encounter's
    obstacle-free straight flight (the ``straight`` reference row: a real
    ``none`` run without obstacles), over the runs that reached the goal.
``nuisance_rate``
    among encounters that would have passed clear (the ``none`` run's minimum
    separation above the safety margin, or, without ``none`` runs, the
    generator's clear design), the fraction of runs with at least one avoiding
    guidance decision (``avoidance.avoid_decisions > 0``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from scipy.stats import norm

from tubeavoid.campaign.config import ALGORITHMS, ALL_CLASSES, REFERENCE
from tubeavoid.params import TrackingParams


def _margin(margin: float | None) -> float:
    """The given safety margin, m, or the parameters' default."""
    return TrackingParams().safety_margin_m if margin is None else float(margin)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``.

    Parameters
    ----------
    k : int
        Successes, ``0 <= k <= n``.
    n : int
        Trials.
    confidence : float
        Two-sided coverage, e.g. 0.95.

    Returns
    -------
    (low, high) : tuple of float
        ``(nan, nan)`` when ``n == 0``.
    """
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return (math.nan, math.nan)
    z = float(norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n)) / (1.0 + z2n)
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return (low, high)


def _r(x: float | None, digits: int = 4) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(float(x), digits)


def rate(k: int, n: int, name: str) -> dict[str, Any]:
    """``{name: k/n, name_ci95: [low, high]}`` (None when ``n == 0``)."""
    lo, hi = wilson_interval(k, n)
    return {name: _r(k / n) if n else None, f"{name}_ci95": [_r(lo), _r(hi)] if n else None}


def distribution(values: Iterable[float | None]) -> dict[str, Any]:
    """n, mean, min, p05, p25, median, p75, p95, max of the finite values."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {k: None for k in ("n", "mean", "min", "p05", "p25", "median", "p75", "p95",
                                  "max")} | {"n": 0}
    q = np.percentile(v, [5, 25, 50, 75, 95])
    return {
        "n": int(v.size),
        "mean": _r(float(v.mean())),
        "min": _r(float(v.min())),
        "p05": _r(float(q[0])),
        "p25": _r(float(q[1])),
        "median": _r(float(q[2])),
        "p75": _r(float(q[3])),
        "p95": _r(float(q[4])),
        "max": _r(float(v.max())),
    }


def _core(rows: Sequence[dict[str, Any]], margin: float) -> dict[str, Any]:
    n = len(rows)
    collided = sum(1 for r in rows if r["outcome"] == "collision")
    goal = sum(1 for r in rows if r["outcome"] == "goal_reached")
    violated = sum(
        1 for r in rows
        if r["outcome"] == "collision"
        or (r["min_separation_m"] is not None and r["min_separation_m"] < margin)
    )
    out: dict[str, Any] = {"n": n, "collisions": collided}
    out |= rate(collided, n, "collision_rate")
    out |= rate(violated, n, "margin_violation_rate")
    out |= rate(goal, n, "goal_reached_rate")
    return out


def clear_encounters(
    rows: Sequence[dict[str, Any]], margin: float | None = None
) -> tuple[set[str], str]:
    """Encounters that would have passed clear, and the basis used.

    With ``none`` rows: those whose ``none`` run did not collide and kept its
    minimum separation above ``margin`` (m; default ``TrackingParams().safety_margin_m``).
    Otherwise the generator's design.
    """
    margin = _margin(margin)
    none_rows = [r for r in rows if r["algorithm"] == "none" and r["outcome"] != "error"]
    if none_rows:
        ids = {
            r["encounter_id"] for r in none_rows
            if r["outcome"] != "collision"
            and r["min_separation_m"] is not None
            and r["min_separation_m"] > margin
        }
        return ids, f"none run: min separation > {margin} m"
    ids = {r["encounter_id"] for r in rows if r["designed_clear"]}
    return ids, "generator design: clear near-miss encounters"


def summarize(
    rows: Sequence[dict[str, Any]],
    algorithms: Sequence[str] | None = None,
    margin: float | None = None,
) -> dict[str, Any]:
    """Per-algorithm statistics of a campaign's result rows (see module docstring).

    Parameters
    ----------
    rows : sequence of dict
        ``results.csv`` rows (:data:`tubeavoid.campaign.results.ROW_FIELDS`).
    algorithms : sequence of str, optional
        Order of the algorithms (default: those present, in tube, cone, none order).
    margin : float, optional
        Safety margin, m: that of the campaign's scenarios
        (:attr:`CampaignConfig.params`); default ``TrackingParams().safety_margin_m``.

    Returns
    -------
    dict
        ``{algorithm: {...}, ..., "definitions": {...}, "generator_check": {...},
        "paired": {...}}``.
    """
    margin = _margin(margin)
    if algorithms is None:
        present = {r["algorithm"] for r in rows}
        algorithms = [a for a in ALGORITHMS if a in present]
    reference = {
        r["encounter_id"]: r for r in rows
        if r["algorithm"] == REFERENCE and r["outcome"] == "goal_reached"
    }
    clear_ids, basis = clear_encounters(rows, margin)
    out: dict[str, Any] = {}
    for alg in algorithms:
        all_rows = [r for r in rows if r["algorithm"] == alg]
        ok = [r for r in all_rows if r["outcome"] != "error"]
        s = _core(ok, margin)
        s["errors"] = len(all_rows) - len(ok)
        s["timeout_rate"] = _r(
            sum(1 for r in ok if r["outcome"] == "timeout") / len(ok)) if ok else None
        s["min_separation_m"] = distribution(r["min_separation_m"] for r in ok)
        t_over, p_over = [], []
        for r in ok:
            ref = reference.get(r["encounter_id"])
            if r["outcome"] != "goal_reached" or ref is None:
                continue
            t_over.append(r["goal_time_s"] - ref["goal_time_s"])
            p_over.append(r["path_length_m"] - ref["path_length_m"])
        s["time_overhead_s"] = distribution(t_over)
        s["path_overhead_m"] = distribution(p_over)
        clear_rows = [r for r in ok if r["encounter_id"] in clear_ids]
        nuisance = sum(1 for r in clear_rows if (r["avoid_decisions"] or 0) > 0)
        s |= rate(nuisance, len(clear_rows), "nuisance_rate")
        s["nuisance_n"] = len(clear_rows)
        s["max_tilt_deg"] = distribution(r["max_tilt_deg"] for r in ok)
        by_class = {}
        for cls in ALL_CLASSES:
            cr = [r for r in ok if r["encounter_class"] == cls]
            if cr:
                c = _core(cr, margin)
                md = distribution(r["min_separation_m"] for r in cr)
                c["min_separation_m"] = {"median": md["median"], "p05": md["p05"]}
                by_class[cls] = c
        s["by_class"] = by_class
        s["by_design"] = {
            name: _core([r for r in ok if bool(r["designed_clear"]) == flag], margin)
            for name, flag in (("collision_course", False), ("clear", True))
        }
        out[alg] = s
    out["generator_check"] = _generator_check(rows)
    out["paired"] = _paired(rows, algorithms, margin)
    out["definitions"] = {
        "safety_margin_m": margin,
        "collision": "separation (vehicle centre to obstacle surface) below the body radius",
        "margin_violation": f"min separation below {margin} m (collisions included)",
        "overhead_baseline": (
            "same encounter's obstacle-free straight flight: a real 'none' run without "
            "obstacles (rows with algorithm 'straight')"
        ),
        "nuisance_basis": basis,
        "maneuver": "any avoiding guidance decision (avoid_decisions > 0)",
        "confidence": "95% Wilson score intervals",
    }
    return out


def _generator_check(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """How many designed collision courses the ``none`` runs actually collided on."""
    none_rows = [
        r for r in rows
        if r["algorithm"] == "none" and r["outcome"] != "error" and not r["designed_clear"]
    ]
    k = sum(1 for r in none_rows if r["outcome"] == "collision")
    missed = sorted(r["encounter_id"] for r in none_rows if r["outcome"] != "collision")
    out = {"collision_courses_flown_by_none": len(none_rows), "none_collided": k}
    out |= rate(k, len(none_rows), "none_collision_rate")
    out["none_not_collided"] = missed[:50]
    return out


def _paired(
    rows: Sequence[dict[str, Any]], algorithms: Sequence[str], margin: float | None = None
) -> dict[str, Any]:
    """Per pair of algorithms on the same encounters: where only one, both or
    neither collided, and the encounters that only one of them fails (a
    collision, or a separation below the safety margin), named."""
    margin = _margin(margin)
    collided: dict[str, dict[str, bool]] = {}
    below: dict[str, dict[str, bool]] = {}
    for r in rows:
        if r["algorithm"] in algorithms and r["outcome"] != "error":
            a, e = r["algorithm"], r["encounter_id"]
            collided.setdefault(a, {})[e] = r["outcome"] == "collision"
            sep = r["min_separation_m"]
            below.setdefault(a, {})[e] = sep is None or sep < margin
    out = {}
    algs = [a for a in algorithms if a in collided]
    for i, a in enumerate(algs):
        for b in algs[i + 1:]:
            common = sorted(set(collided[a]) & set(collided[b]))
            ca = np.array([collided[a][e] for e in common], dtype=bool)
            cb = np.array([collided[b][e] for e in common], dtype=bool)
            ma = np.array([below[a][e] for e in common], dtype=bool)
            mb = np.array([below[b][e] for e in common], dtype=bool)
            ids = np.array(common, dtype=object)
            out[f"{a}_vs_{b}"] = {
                "n": len(common),
                f"only_{a}_collided": int(np.sum(ca & ~cb)),
                f"only_{b}_collided": int(np.sum(~ca & cb)),
                "both_collided": int(np.sum(ca & cb)),
                "neither_collided": int(np.sum(~ca & ~cb)),
                f"only_{a}_collided_ids": [str(x) for x in ids[ca & ~cb]],
                f"only_{b}_collided_ids": [str(x) for x in ids[~ca & cb]],
                f"only_{a}_below_margin": int(np.sum(ma & ~mb)),
                f"only_{b}_below_margin": int(np.sum(~ma & mb)),
                "both_below_margin": int(np.sum(ma & mb)),
            }
    return out
