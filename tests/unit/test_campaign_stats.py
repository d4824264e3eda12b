"""Campaign statistics: Wilson intervals against published values, summary figures."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.campaign.results import ROW_FIELDS
from tubeavoid.campaign.stats import clear_encounters, distribution, summarize, wilson_interval

Z95 = 1.959963984540054  # standard normal 97.5 % quantile


def reference_wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson (1927) score interval written out from the closed form."""
    p = k / n
    a = 2 * n * p + z * z
    b = z * math.sqrt(z * z + 4 * n * p * (1 - p))
    c = 2 * (n + z * z)
    return ((a - b) / c, (a + b) / c)


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # Newcombe (1998), Statistics in Medicine 17:857, Table I, method 3
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        (29, 29, 0.8830, 1.0),
        # textbook small-sample values
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
    ],
)
def test_wilson_matches_published_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5)
    assert hi == pytest.approx(high, abs=5e-5)
    ref = reference_wilson(k, n)
    assert lo == pytest.approx(max(ref[0], 0.0), abs=1e-12)
    assert hi == pytest.approx(min(ref[1], 1.0), abs=1e-12)


def test_wilson_other_confidence_and_empty():
    # 99 %: z = 2.5758293035489
    lo, hi = wilson_interval(81, 263, 0.99)
    ref = reference_wilson(81, 263, 2.5758293035489004)
    assert (lo, hi) == pytest.approx(ref, abs=1e-12)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 2000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_contains_estimate_and_is_symmetric(kn):
    k, n = kn
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    lo2, hi2 = wilson_interval(n - k, n)
    assert lo2 == pytest.approx(1.0 - hi, abs=1e-12)
    assert hi2 == pytest.approx(1.0 - lo, abs=1e-12)
    # half-width <= z / (2 sqrt(n)) / sqrt(1 + z^2 / n): never wider than z / sqrt(n)
    assert hi - lo <= Z95 / math.sqrt(n) / math.sqrt(1 + Z95**2 / n) + 1e-12


def _row(enc, alg, outcome, min_sep, goal_time=None, path=None, avoid=0, cls="crossing",
         clear=False):
    row = {k: None for k in ROW_FIELDS}
    row.update(
        encounter_id=enc, encounter_class=cls, designed_clear=clear, algorithm=alg,
        outcome=outcome, collided=outcome == "collision", min_separation_m=min_sep,
        goal_time_s=goal_time, path_length_m=path, avoid_decisions=avoid, error="",
        max_tilt_deg=10.0,
    )
    return row


def _campaign_rows():
    rows = []
    # e0: collision course; tube avoids with a detour, none collides
    rows += [_row("e0", "tube", "goal_reached", 2.5, 12.0, 33.0, avoid=30),
             _row("e0", "none", "collision", 0.39),
             _row("e0", "straight", "goal_reached", None, 10.0, 30.0)]
    # e1: collision course; tube grazes the margin, none collides
    rows += [_row("e1", "tube", "goal_reached", 1.5, 11.0, 31.0, avoid=10, cls="head_on"),
             _row("e1", "none", "collision", 0.38, cls="head_on"),
             _row("e1", "straight", "goal_reached", None, 10.0, 30.0, cls="head_on")]
    # e2: clear; tube maneuvers anyway (nuisance), none passes at 3 m
    rows += [_row("e2", "tube", "goal_reached", 3.5, 10.5, 30.2, avoid=2, clear=True),
             _row("e2", "none", "goal_reached", 3.0, 10.0, 30.0, clear=True),
             _row("e2", "straight", "goal_reached", None, 10.0, 30.0, clear=True)]
    # e3: clear by design but none came within 1.9 m: not "would have passed clear"
    rows += [_row("e3", "tube", "collision", 0.2, clear=True, cls="head_on"),
             _row("e3", "none", "goal_reached", 1.9, 10.0, 30.0, clear=True, cls="head_on"),
             _row("e3", "straight", "goal_reached", None, 10.0, 30.0, clear=True, cls="head_on")]
    return rows


def test_summary_figures_on_a_hand_made_campaign():
    s = summarize(_campaign_rows(), ["tube", "none"])
    t, n = s["tube"], s["none"]
    assert t["n"] == 4 and n["n"] == 4
    assert t["collision_rate"] == 0.25
    assert t["collision_rate_ci95"] == pytest.approx(
        [round(x, 4) for x in wilson_interval(1, 4)])
    assert n["collision_rate"] == 0.5
    # margin violations: e1 (1.5 m) and the e3 collision
    assert t["margin_violation_rate"] == 0.5
    assert n["margin_violation_rate"] == 0.75
    assert t["goal_reached_rate"] == 0.75
    # overheads against the straight rows: 2, 1, 0.5 s and 3, 1, 0.2 m
    assert t["time_overhead_s"]["n"] == 3
    assert t["time_overhead_s"]["median"] == pytest.approx(1.0)
    assert t["time_overhead_s"]["mean"] == pytest.approx(3.5 / 3, abs=1e-4)
    assert t["path_overhead_m"]["max"] == pytest.approx(3.0)
    assert n["time_overhead_s"]["median"] == pytest.approx(0.0)
    # only e2 would have passed clear (none min sep 3.0 > 2.0); tube maneuvered there
    assert t["nuisance_n"] == 1 and t["nuisance_rate"] == 1.0
    assert n["nuisance_rate"] == 0.0
    assert s["definitions"]["nuisance_basis"].startswith("none run")
    # per class
    assert t["by_class"]["head_on"]["n"] == 2
    assert t["by_class"]["head_on"]["collision_rate"] == 0.5
    assert t["by_class"]["crossing"]["collision_rate"] == 0.0
    assert t["by_design"]["clear"]["n"] == 2
    # the generator check counts the designed collision courses (e0, e1) none hit
    assert s["generator_check"]["none_collided"] == 2
    assert s["generator_check"]["none_collision_rate"] == 1.0
    p = s["paired"]["tube_vs_none"]
    assert (p["only_tube_collided"], p["only_none_collided"], p["both_collided"],
            p["neither_collided"]) == (1, 2, 0, 1)
    # the encounters that only one fails are named, and counted against the margin too
    assert len(p["only_tube_collided_ids"]) == 1 and len(p["only_none_collided_ids"]) == 2
    below = {a: {r["encounter_id"] for r in _campaign_rows() if r["algorithm"] == a
                 and (r["min_separation_m"] is None or r["min_separation_m"] < 2.0)}
             for a in ("tube", "none")}  # fmt: skip
    assert p["only_tube_below_margin"] == len(below["tube"] - below["none"])
    assert p["only_none_below_margin"] == len(below["none"] - below["tube"])
    assert p["both_below_margin"] == len(below["tube"] & below["none"])


def test_nuisance_falls_back_to_design_without_none_runs():
    rows = [r for r in _campaign_rows() if r["algorithm"] != "none"]
    ids, basis = clear_encounters(rows)
    assert ids == {"e2", "e3"}
    assert basis.startswith("generator design")
    s = summarize(rows, ["tube"])
    assert s["tube"]["nuisance_n"] == 2
    assert s["tube"]["nuisance_rate"] == 0.5  # e3's tube run made no avoid decision


def test_error_rows_are_counted_not_scored():
    rows = _campaign_rows()
    bad = _row("e4", "tube", "error", None)
    bad["error"] = "RuntimeError: boom"
    s = summarize([*rows, bad], ["tube"])
    assert s["tube"]["errors"] == 1
    assert s["tube"]["n"] == 4


def test_distribution_quantiles():
    d = distribution([float(i) for i in range(101)] + [None, math.nan])
    assert d["n"] == 101
    assert d["median"] == 50.0
    assert d["p05"] == 5.0 and d["p95"] == 95.0
    assert distribution([])["n"] == 0


def test_replays_are_chosen_among_failures_and_the_closest_approach():
    from tubeavoid.campaign.replays import select_replays

    rows = _campaign_rows()
    picks = select_replays(rows, ["tube", "none"], max_failures=3)
    assert {r["algorithm"] for r, _ in picks} == {"tube"}  # none is not an avoider
    tube = [r for r in rows if r["algorithm"] == "tube"]
    collided = sorted((r for r in tube if r["outcome"] == "collision"),
                      key=lambda r: r["min_separation_m"])
    assert [r for r, why in picks if why == "collision"] == collided[:3]
    safe = [r for r in tube if r["outcome"] != "collision"]
    closest = min(safe, key=lambda r: r["min_separation_m"])
    assert [r for r, why in picks if why == "closest approach"] == [closest]
