"""Sentences that explain a difference from the paper, built from what the run shows.

Facts are stated as facts; causes that cannot be read off the run are
labelled "Hypothesis".
"""

from __future__ import annotations

import numpy as np

from tubeavoid.paper import PAPER_SOURCE_WINDOWS, PaperEvent, paper_events
from tubeavoid.reproduce.facts import Facts, fmt_vec
from tubeavoid.reproduce.facts import fmt_time as _s


def _signed(d: float, unit: str) -> str:
    if unit == "s":
        return f"{abs(d):.2f} s {'later' if d > 0 else 'earlier'}"
    return f"{abs(d):.2f} m {'larger' if d > 0 else 'smaller'}"


def _caveat(f: Facts) -> str:
    if f.scenario.notes and "reading" in f.scenario.notes:
        return (" Hypothesis: our reading of the damaged Table 3 (scenario notes) differs "
                "from the paper's obstacle motion.")
    return ""


def _line(c: float | None) -> str:
    """Eq. (4) clearance of the constant-velocity line, in words."""
    if c is None:
        return "no eq. (4) clearance available"
    if c <= 0.0:
        return f"the constant-velocity line of eq. (4) comes {-c:.2f} m inside its r_s"
    return f"the constant-velocity line of eq. (4) passes {c:.2f} m outside its r_s"


def _paper_source(run: str, t: float) -> int | None:
    for w in PAPER_SOURCE_WINDOWS:
        if w.run == run and w.start_s - 1e-9 <= t < w.end_s - 1e-9:
            return w.obstacle
    return None


def _vehicle_caveat() -> str:
    return (" Hypothesis: the paper's vehicle model and controller (from [24], not given) fly a "
            "different speed profile.")


def explain_missing(pe: PaperEvent, f: Facts) -> str:
    if f.shortened and pe.value > f.r.t[-1]:
        return (f"Not reached: the run was shortened to {f.r.t[-1]:.2f} s "
                f"(duration override); the paper's event is at {pe.value:.2f} s.")
    j = pe.obstacle
    if pe.key == "collision":
        e = f.ev("min_separation", 0)
        text = (f"The baseline does not collide in our reconstruction: its closest approach is "
                f"{e.value:.2f} m at {e.time_s:.2f} s, above the {f.r.body_radius_m:g} m body "
                f"radius; {f.guidance_state(e.time_s)} then.")
        if f.r.dec_avoid.any():
            g0 = int(np.argmax(f.r.dec_avoid))
            fb = str(f.r.dec_fallback[g0])
            text += (f" Its first avoidance decision ({f.r.dec_t[g0]:.2f} s) aims at "
                     f"{fmt_vec(f.r.dec_aiming[g0])}")
            if fb == "max_clearance":
                text += (" after pruning every tangent-circle candidate (max-clearance "
                         "fallback)")
            n_fb = int(np.count_nonzero(f.r.dec_fallback[f.r.dec_avoid.astype(bool)] != ""))
            text += (f"; {n_fb} of its {int(f.r.dec_avoid.sum())} avoidance decisions used a "
                     f"fallback.")
        return text + (" Hypothesis: [24] is not available, and our reconstruction of it "
                       "(guidance/cone.py, from the paper's description) differs from the "
                       "paper's baseline in its candidates or its pruning.")
    if pe.key in ("threat_start", "threat_end") and j is not None:
        if f.t_of("threat_start", j) is None:
            clear = [c for g in range(f.r.dec_t.size)
                     if (c := f.predicted_clearance(g, j)) is not None]
            used = f.t_of("estimate_used", j)
            extra = (f"; at best (over the decisions with an estimate of it) "
                     f"{_line(min(clear))}" if clear else "")
            return (f"In our run {f.name(j)} is never on a collision course: its tracks are "
                    f"{f.track_list(j)}, usable from {_s(used)}{extra}.{_caveat(f)}")
        return (f"In our run {f.name(j)} is still a threat at the last decision "
                f"({f.r.dec_t[-1]:.2f} s).")
    if pe.key == "cluster_removed" and j is not None:
        return (f"Our tracks of {f.name(j)}: {f.track_list(j)}; the last one is still alive "
                f"when the run ends at {f.r.t[-1]:.2f} s.")
    if pe.key == "goal":
        return f"Our run ended with {f.r.outcome} at {f.r.t[-1]:.2f} s."
    return "Did not happen in our run."


def explain_difference(pe: PaperEvent, ours: float, f: Facts) -> str:
    d = ours - pe.value
    j = pe.obstacle
    key = pe.key
    head = f"Ours is {_signed(d, pe.unit)}"
    if key == "detected":
        entry = f.t_of("sensor_entry", j)
        text = (f"{head}: {f.name(j)}'s surface comes within {f.r.sensor_range_m:g} m at "
                f"{_s(entry)} and the first scan with returns on it is at {ours:.2f} s")
        if f.in_run(pe.value):
            text += (f"; at the paper's {pe.value:.2f} s our vehicle is at {f.pos(pe.value)}, "
                     f"{f.sep(j, pe.value):.1f} m from the surface")
        return text + "." + _caveat(f)
    if key == "estimate_used":
        det = f.t_of("detected", j)
        lag = ours - det if det is not None else float("nan")
        conv = f.scenario.params.tracking.convergence_time_s
        text = (f"{head}: our track became usable {lag:.2f} s after our detection at "
                f"{_s(det)} (convergence period {conv:g} s)")
        paper_det = [e for e in paper_events(f.run) if e.key == "detected" and e.obstacle == j]
        if paper_det and det is not None:
            text += (f", so the difference is the detection's ({det - paper_det[0].value:+.2f} s)"
                     if abs(lag - conv) < 0.026 else
                     f"; the paper's lag is {pe.value - paper_det[0].value:.2f} s")
        return text + "."
    if key in ("avoid_start", "threat_start"):
        jj = 0 if j is None else j
        used = f.t_of("estimate_used", jj)
        text = f"{head}: "
        if used is not None and abs(ours - used) < 0.026:
            text += (f"the collision course is found at the first decision with a usable "
                     f"estimate of {f.name(jj)} ({used:.2f} s), as in the paper, so the "
                     f"difference is that of the estimate's start")
        else:
            g = f.decision(used) if used is not None else None
            c = f.predicted_clearance(g, jj) if g is not None else None
            text += f"{f.name(jj)}'s estimate is usable from {_s(used)}"
            if c is not None:
                text += (f", but eq. (4) finds no collision course then (predicted clearance "
                         f"{c:.2f} m beyond r_s)")
            text += f" and its first collision course is at {ours:.2f} s"
        return text + "." + (_caveat(f) if j is not None else "")
    if key in ("threat_end", "avoid_end"):
        return _explain_threat_end(pe, ours, f)
    if key == "min_separation" and pe.quantity == "value":
        t_min = f.t_of("min_separation", j)
        text = (f"{head}: our closest approach to {f.name(j)} is {ours:.2f} m at {t_min:.2f} s "
                f"({'below' if ours < f.r.safety_margin_m else 'above'} the "
                f"{f.r.safety_margin_m:g} m margin); {f.guidance_state(t_min)}")
        deficit = f.radius_deficit(j, t_min)
        if deficit:
            text += f"; {deficit}"
        start, end = f.t_of("threat_start", j), f.t_of("threat_end", j)
        if start is not None:
            text += (f"; {f.name(j)} was on a collision course from {start:.2f} s to "
                     f"{_s(end)}")
        return text + "." + _caveat(f)
    if key == "min_separation":
        start = f.t_of("threat_start", j)
        paper_start = [e.value for e in paper_events(f.run)
                       if e.key in ("threat_start", "avoid_start") and e.obstacle in (j, None)]
        text = f"{head}: our avoidance of {f.name(j)} starts at {_s(start)}"
        if paper_start:
            text += f" (paper {min(paper_start):.2f} s)"
        text += f"; at our closest approach {f.guidance_state(ours)}"
        src = _paper_source(f.run, pe.value)
        if src is not None:
            text += f" (the paper's aiming point comes from {f.name(src)}'s tube then)"
        return text + "." + _caveat(f)
    if key == "sensor_exit":
        text = f"{head}: {f.name(j)}'s surface leaves our {f.r.sensor_range_m:g} m range at "
        text += f"{ours:.2f} s"
        if f.in_run(pe.value):
            text += (f"; at the paper's {pe.value:.2f} s our vehicle is at {f.pos(pe.value)}, "
                     f"{f.sep(j, pe.value):.1f} m from it")
        return text + "." + _caveat(f)
    if key == "cluster_removed":
        trs = f.tracks[j]
        text = (f"{head}: our tracks of {f.name(j)} are {f.track_list(j)}; the last is removed "
                f"at {ours:.2f} s ({f.removal_case(ours)})")
        last = f.last_scan_with_returns(j)
        exit_t = f.t_of("sensor_exit", j)
        text += f", the last scan with returns on it is at {_s(last)}, its surface leaves range "
        text += f"at {_s(exit_t)}"
        if len(trs) > 1:
            text += (f". The tracker lost it and started a new track "
                     f"(first track removed at {_s(trs[0]['removed_s'])})")
        return text + "." + _caveat(f)
    if key == "goal":
        length = f.r.path_length_m()
        end = f.t_of("avoid_end")
        cruise = f.scenario.params.control.cruise_speed_mps
        text = (f"{head}: our vehicle flies {length:.1f} m in {ours:.2f} s (mean "
                f"{length / ours:.2f} m/s, position-loop speed limit {cruise:g} m/s, goal "
                f"tolerance {f.scenario.params.sim.goal_tolerance_m:g} m)")
        paper_end = [e.value for e in paper_events(f.run) if e.key == "avoid_end"]
        if end is not None and paper_end:
            text += (f"; from the end of avoidance to the goal it needs {ours - end:.2f} s, "
                     f"the paper's vehicle {pe.value - paper_end[0]:.2f} s")
        return text + "." + _vehicle_caveat()
    if key == "collision":
        return (f"{head}: our baseline collides at {ours:.2f} s; "
                f"{f.guidance_state(ours)} just before.")
    return f"{head}."


def _explain_threat_end(pe: PaperEvent, ours: float, f: Facts) -> str:
    d = ours - pe.value
    head = f"Ours is {_signed(d, pe.unit)}"
    if pe.key == "threat_end":
        obstacles = [pe.obstacle]
    else:
        last = int(np.flatnonzero(f.r.dec_avoid)[-1])
        obstacles = [j for j in range(len(f.r.radii)) if f.threat_at(last, j)]
    parts = []
    for j in obstacles:
        ends = [tr["removed_s"] for tr in f.tracks[j]]
        j_end = f.t_of("threat_end", j)
        if j_end is not None and any(e is not None and abs(e - j_end) < 1e-6 for e in ends):
            parts.append(f"the threat of {f.name(j)} ends at {j_end:.2f} s because the tracker "
                         f"removed its track then ({f.removal_case(j_end)}), not because eq. (4) "
                         f"cleared (its tracks: {f.track_list(j)})")
            continue
        if f.in_run(pe.value):
            g = f.decision(pe.value)
            if g is not None and d > 0 and f.threat_at(g, j):
                c = f.predicted_clearance(g, j)
                parts.append(f"at the paper's {pe.value:.2f} s our {f.name(j)} is still on a "
                             f"collision course ({_line(c)}), our vehicle at "
                             f"{f.pos(pe.value)}, {f.sep(j, pe.value):.2f} m from its surface")
                continue
            parts.append(f"at the paper's {pe.value:.2f} s our vehicle is "
                         f"{f.sep(j, pe.value):.2f} m from {f.name(j)}'s surface")
    if pe.key == "avoid_end":
        last_paper = max((e for e in paper_events(f.run) if e.key == "threat_end"),
                         key=lambda e: e.value, default=None)
        if last_paper is not None and last_paper.obstacle not in obstacles:
            k = last_paper.obstacle
            if f.t_of("threat_start", k) is None:
                parts.append(f"the paper's last threat, {f.name(k)}, is never on a collision "
                             f"course in our run")
            else:
                parts.append(f"the paper's last threat, {f.name(k)}, stops being one at "
                             f"{_s(f.t_of('threat_end', k))} in our run")
        parts.insert(0, "our last collision course is with " +
                     " and ".join(f.name(j) for j in obstacles))
    text = head + (": " + "; ".join(parts) if parts else "")
    esc = f.escape_span()
    if esc is not None and esc[1] >= ours - 0.2:
        text += (f". Guidance used the escape fallback (vehicle inside an estimated r_s sphere) "
                 f"from {esc[0]:.2f} to {esc[1]:.2f} s")
    return text + "." + _caveat(f)
