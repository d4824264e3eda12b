"""The comparison with the paper: events, aiming points, aiming-point sources."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubeavoid.paper import PAPER_AIMING_POINTS, PAPER_SOURCE_WINDOWS, paper_events
from tubeavoid.reproduce.explain import explain_difference, explain_missing
from tubeavoid.reproduce.facts import Facts, fmt_vec
from tubeavoid.reproduce.specs import DISTANCE_TOLERANCE_M, TIME_TOLERANCE_S
from tubeavoid.scenario import Scenario
from tubeavoid.sim import RunResult


@dataclass(frozen=True)
class ComparisonRow:
    """One line of the event table.

    Attributes
    ----------
    run : str
        Run name (``sim1_tube``, ``sim1_cone``, ``sim2_tube``).
    key, obstacle, quantity : str, int or None, str
        Event key (:mod:`tubeavoid.sim.events`), obstacle index, ``"time"`` or
        ``"value"``.
    label, letter, where : str, str or None, str
        Description, the paper's point letter, where the paper says it.
    paper, ours : float or None
        The paper's value and ours (s or m); ours None: did not happen.
    unit : str
        ``"s"`` or ``"m"``.
    difference : float or None
        ``ours - paper``.
    explanation : str
        Why they differ (empty when within tolerance).
    inferred : bool
        The paper's value is inferred from the text (see ``note``).
    note : str
        The text behind an inferred value.
    """

    run: str
    key: str
    obstacle: int | None
    quantity: str
    label: str
    letter: str | None
    where: str
    paper: float | None
    ours: float | None
    unit: str
    difference: float | None
    explanation: str
    inferred: bool = False
    note: str = ""

    @property
    def needs_explanation(self) -> bool:
        """Ours is missing, or differs by more than the tolerance of its unit."""
        if self.ours is None:
            return True
        tol = TIME_TOLERANCE_S if self.unit == "s" else DISTANCE_TOLERANCE_M
        return self.difference is not None and abs(self.difference) > tol + 1e-9


def compare_run(run: str, result: RunResult, scenario: Scenario,
                full_duration_s: float | None = None) -> list[ComparisonRow]:
    """Compare one run with the paper, event by event.

    Parameters
    ----------
    run : str
        Run name (``sim1_tube``, ``sim1_cone`` or ``sim2_tube``).
    result : RunResult
        Our run.
    scenario : Scenario
        The scenario it flew (its parameters are used by the explanations).
    full_duration_s : float, optional
        The scenario's own duration, s, when ``scenario`` was shortened.

    Returns
    -------
    list of ComparisonRow
        One row per entry of :func:`tubeavoid.paper.paper_events`.
    """
    facts = Facts(run, result, scenario, full_duration_s or scenario.duration_s)
    rows = []
    for pe in paper_events(run):
        e = facts.ev(pe.key, pe.obstacle)
        ours = None if e is None else (e.time_s if pe.quantity == "time" else e.value)
        diff = None if ours is None else ours - pe.value
        row = ComparisonRow(run, pe.key, pe.obstacle, pe.quantity, pe.label, pe.letter, pe.where,
                            pe.value, ours, pe.unit, diff, "", pe.inferred, pe.note)
        if row.needs_explanation:
            text = (explain_missing(pe, facts) if ours is None
                    else explain_difference(pe, ours, facts))
            row = dataclasses.replace(row, explanation=text)
        rows.append(row)
    return rows


def aiming_point_rows(runs: dict[str, RunResult], scenarios: dict[str, Scenario]) -> list[dict]:
    """Aiming point at the first avoidance decision, paper vs ours (Sim I, Figs. 14, 15).

    Returns
    -------
    list of dict
        ``run``, ``paper_time_s``, ``paper_point``, ``ours_time_s``,
        ``ours_point`` (NED m, None without an avoidance decision),
        ``distance_m``, ``explanation``.
    """
    from tubeavoid.viz.series import construction_series

    out = []
    for ap in PAPER_AIMING_POINTS:
        r = runs.get(ap.run)
        if r is None:
            continue
        row: dict[str, Any] = {"run": ap.run, "paper_time_s": ap.time_s,
                               "paper_point": ap.point, "where": ap.where,
                               "ours_time_s": None, "ours_point": None, "distance_m": None,
                               "explanation": "no avoidance decision in our run"}
        if r.dec_avoid.any():
            g = int(np.argmax(r.dec_avoid))
            sc = scenarios[ap.run]
            prm = sc.params.guidance if r.algorithm == "tube" else sc.params.cone
            s = construction_series(r, g, prm)
            ours = s["chosen"]
            paper = np.asarray(ap.point, float)
            dist = float(np.linalg.norm(ours - paper))
            near = int(np.argmin(np.linalg.norm(s["candidates"] - paper, axis=1)))
            d_near = float(np.linalg.norm(s["candidates"][near] - paper))
            check = "passes" if s["passed"][near] else "fails"
            pos = r.dec_uav_position[g]
            text = ""
            if dist > DISTANCE_TOLERANCE_M:
                text = (f"Ours is chosen at {r.dec_t[g]:.2f} s with the vehicle at "
                        f"{fmt_vec(pos)} (velocity {fmt_vec(r.dec_uav_velocity[g])} m/s); of "
                        f"our {len(s['candidates'])} candidates the nearest to the paper's point "
                        f"is {d_near:.2f} m from it and {check} our pruning check.")
                if s["fallback"]:
                    text += f" Our decision used the {s['fallback']} fallback."
                elif s["passed"][near] and r.algorithm == "tube":
                    d_ours = float(np.linalg.norm(ours - r.goal))
                    d_cand = float(np.linalg.norm(s["candidates"][near] - r.goal))
                    text += (f" Eq. (11) prefers ours: {d_ours:.2f} m from the goal against "
                             f"{d_cand:.2f} m.")
            row.update(ours_time_s=float(r.dec_t[g]), ours_point=tuple(float(v) for v in ours),
                       distance_m=dist, explanation=text)
        out.append(row)
    return out


def source_window_rows(result: RunResult, run: str = "sim2_tube") -> list[dict]:
    """Which obstacle's tube gave the aiming point, per window the paper describes (Fig. 21).

    Returns
    -------
    list of dict
        ``start_s``, ``end_s``, ``paper_obstacle`` (1-based), ``counts``
        (1-based obstacle, 0 goal, -1 fallback -> number of our decisions),
        ``n`` decisions in the window, ``agree`` fraction of decisions
        whose source is the paper's obstacle.
    """
    from tubeavoid.viz.series import cluster_series

    cs = cluster_series(result)
    out = []
    for w in PAPER_SOURCE_WINDOWS:
        if w.run != run:
            continue
        sel = (cs["dec_t"] >= w.start_s - 1e-9) & (cs["dec_t"] < w.end_s - 1e-9)
        src = cs["source_obstacle"][sel]
        vals, counts = np.unique(src, return_counts=True)
        n = int(sel.sum())
        out.append({
            "start_s": w.start_s, "end_s": w.end_s, "paper_obstacle": w.obstacle + 1,
            "where": w.where, "n": n,
            "counts": {int(v): int(c) for v, c in zip(vals, counts, strict=True)},
            "agree": float(np.mean(src == w.obstacle + 1)) if n else None,
        })
    return out
