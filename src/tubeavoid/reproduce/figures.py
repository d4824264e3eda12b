"""The reproduction's figures: which ones, from which series, with which marks."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path

import numpy as np

from tubeavoid.paper import PAPER_AIMING_POINTS, paper_events
from tubeavoid.reproduce.facts import Facts
from tubeavoid.reproduce.specs import FIGURES_TASK, SHORT_NAMES, FigureInfo, ProgressFn
from tubeavoid.scenario import Scenario
from tubeavoid.sim import RunResult


def _letters(run: str, facts: Facts) -> list[tuple[str, str, float | None, float | None]]:
    """(letter, label, our time, paper time) of the paper's lettered points of a run."""
    out, seen = [], set()
    events = paper_events(run)
    for pe in events:
        if pe.letter is None or pe.letter in seen:
            continue
        seen.add(pe.letter)
        label = pe.label
        ours = facts.t_of(pe.key, pe.obstacle)
        if pe.key == "collision" and ours is None:
            ours = facts.t_of("min_separation", 0)
            label = "closest approach (paper: collision)"
        paper_t = next((e.value for e in events if e.letter == pe.letter
                        and e.quantity == "time"), None)
        out.append((pe.letter, label, ours, paper_t))
    return out


def _sim_figures(
    sim: str,
    runs: dict[str, RunResult],
    scenarios: dict[str, Scenario],
    facts: dict[str, Facts],
) -> list[tuple[str, str, str, Callable[[Path], Path]]]:
    """Figure specs (file name, description, paper figure, render(path)) of one scenario."""
    from tubeavoid.viz import figures as F
    from tubeavoid.viz import scene as V
    from tubeavoid.viz import series as S

    specs: list[tuple[str, str, str, Callable[[Path], Path]]] = []
    one = sim == "sim1"
    primary, cone = f"{sim}_tube", f"{sim}_cone"
    pr, pf = runs[primary], facts[primary]
    title = "Simulation I" if one else "Simulation II"
    marks = S.event_marks(pr, SHORT_NAMES[primary], _letters(primary, pf))
    group = {SHORT_NAMES[k]: v for k, v in runs.items() if k.startswith(sim)}
    cmarks = []
    if cone in runs:
        own = {m.letter for m in marks}
        cmarks = [m for m in S.event_marks(runs[cone], SHORT_NAMES[cone],
                                           _letters(cone, facts[cone]))
                  if m.letter not in own]
    n_obs = len(pr.radii)
    spheres: list[tuple[str, float, list[int] | None, str | None]] = []
    for j in range(n_obs):
        e = pf.ev("min_separation", j)
        spheres.append((f"closest approach to obstacle {j + 1}" if n_obs > 1 else
                        "tube's closest approach", e.time_s, [j] if n_obs > 1 else None,
                        SHORT_NAMES[primary]))
    if cone in runs:
        rc = runs[cone]
        hit = rc.collision_time_s is not None
        t_c = rc.collision_time_s if hit else facts[cone].t_of("min_separation", 0)
        spheres.append(("baseline's collision" if hit else "baseline's closest approach", t_c,
                        None, SHORT_NAMES[cone]))
    traj = S.trajectory_series(group, marks + cmarks, spheres)
    fig_no = {  # the paper's figure numbers
        "traj": "Fig. 7" if one else "Fig. 16", "att": "Fig. 8" if one else "Fig. 17",
        "rates": "Fig. 9" if one else "Fig. 18", "vel": "Fig. 10" if one else "Fig. 19",
        "speed": "Fig. 11" if one else "Fig. 20", "sep": "Fig. 12" if one else "Fig. 22",
    }
    specs.append((f"{sim}_trajectory_3d.png",
                  "3-D trajectories of the UAV and obstacles, spheres at the closest approaches, "
                  "lettered events (altitude −z up).", fig_no["traj"],
                  partial(V.render_trajectory_3d, traj,
                          f"{title}: trajectories (NED; plotted altitude = −z)")))
    specs.append((f"{sim}_trajectory_views.png",
                  "Top view (x-y) and side view (x-altitude) of the same trajectories, with r "
                  "and r + margin circles.", fig_no["traj"],
                  partial(V.render_trajectory_views, traj, f"{title}: top and side views")))
    avoid = S.avoid_intervals(pr)
    tilt = scenarios[primary].params.control.max_tilt_deg
    att = {k: S.attitude_series(v) for k, v in group.items()}
    specs.append((f"{sim}_attitude.png",
                  "Roll, pitch, yaw; roll/pitch commands and the ±20° limit.", fig_no["att"],
                  lambda p: F.render_attitude(att, f"{title}: attitude (shaded: bounding tube "
                                              "avoiding)", p, tilt, marks, avoid)))
    rates = {k: S.body_rate_series(v) for k, v in group.items()}
    specs.append((f"{sim}_body_rates.png", "Body rates p, q, r.", fig_no["rates"],
                  lambda p: F.render_triplet(rates, "rates_degps",
                                             ("roll rate p", "pitch rate q", "yaw rate r"),
                                             "deg/s", f"{title}: body rates (body FRD)", p,
                                             marks, avoid)))
    vb = {k: S.body_velocity_series(v) for k, v in group.items()}
    specs.append((f"{sim}_body_velocity.png", "Velocity in the body frame u, v, w.",
                  fig_no["vel"],
                  lambda p: F.render_triplet(vb, "velocity_body",
                                             ("u (forward)", "v (right)", "w (down)"), "m/s",
                                             f"{title}: velocity in the body frame (FRD)", p,
                                             marks, avoid)))
    sp = {k: S.speed_series(v) for k, v in group.items()}
    cruise = scenarios[primary].params.control.cruise_speed_mps
    specs.append((f"{sim}_speed.png", "Speed and horizontal speed with the position loop's limit.",
                  fig_no["speed"],
                  lambda p: F.render_speed(sp, f"{title}: speed", p, cruise, marks, avoid)))
    sep = {k: S.separation_series(v) for k, v in group.items()}
    specs.append((f"{sim}_separation.png",
                  "Distance to each obstacle's surface, safety margin, body radius, sensor "
                  "range, detection and exit.", fig_no["sep"],
                  lambda p: F.render_separation(
                      sep, f"{title}: distance from the UAV to the obstacle surface", p, marks)))
    ks = S.kalman_series(pr, 0)
    if ks["t_est"].size:
        specs.append((f"{sim}_kalman.png" if one else f"{sim}_kalman_obstacle1.png",
                      "Kalman estimates of obstacle 1 against truth: position, velocity, "
                      "acceleration (x, y, z rows).", "Fig. 13",
                      partial(F.render_kalman, ks,
                              f"{title}: Kalman estimate of obstacle 1 vs truth (NED)")))
    if not one:
        cs = S.cluster_series(pr)
        specs.append(("sim2_cluster_management.png",
                      "CL case, clusters, tracks on a collision course and the source of the "
                      "aiming point.", "Fig. 21",
                      lambda p: F.render_cluster(cs, "Simulation II: cluster management", p,
                                                 marks)))
    paper_ap = {a.run: a.point for a in PAPER_AIMING_POINTS}
    gp = scenarios[primary].params.guidance
    first = S.first_decision_index(pr, pf.t_of("avoid_start"))
    if first is not None and pr.dec_avoid[first]:
        c1 = S.construction_series(pr, first, gp)
        specs.append(("sim1_tube_construction.png" if one else "sim2_tube_first_decision.png",
                      "Bounding-tube candidates at the first avoidance decision: pruned, kept, "
                      "chosen; predicted obstacle path; UAV and velocity.",
                      "Fig. 14" if one else "Fig. 23",
                      partial(V.render_construction, c1,
                              f"{title}: bounding tube at the first avoidance decision, "
                              f"t = {c1['t']:.2f} s", paper_point=paper_ap.get(primary))))
    if not one:
        covered = S.covers_all(pr) & pr.dec_avoid.astype(bool)
        if covered.any():
            c3 = S.construction_series(pr, int(np.argmax(covered)), gp)
            specs.append(("sim2_tube_all_tracks.png",
                          "Bounding tubes at the first avoidance decision with estimates of all "
                          "three obstacles.", "Fig. 24",
                          partial(V.render_construction, c3,
                                  f"{title}: bounding tubes at the first avoidance decision "
                                  f"using all tracks, t = {c3['t']:.2f} s")))
    if cone in runs and runs[cone].dec_avoid.any():
        rc = runs[cone]
        cc = S.construction_series(rc, int(np.argmax(rc.dec_avoid)),
                                   scenarios[cone].params.cone)
        specs.append((f"{sim}_cone_candidates.png",
                      "Baseline (collision cone) candidates at its first avoidance decision: "
                      "pruned by short-term motion, kept, chosen.", "Fig. 15",
                      partial(V.render_construction, cc,
                              f"{title}: baseline collision-cone candidates at its first "
                              f"avoidance decision, t = {cc['t']:.2f} s",
                              paper_point=paper_ap.get(cone))))
    return specs


def make_figures(
    out_dir: Path,
    runs: dict[str, RunResult],
    scenarios: dict[str, Scenario],
    facts: dict[str, Facts],
    progress: ProgressFn | None = None,
    workers: int | None = None,
) -> list[FigureInfo]:
    """Draw every figure of the runs into ``out_dir``.

    ``progress("figures", done, total)`` is called before the first and after
    each figure. ``workers`` processes draw them (default: 2, or 1 on a
    single core; forked, on Linux only, so that the figures' closures need no
    pickling; elsewhere, and with ``workers=1``, in this process). The files
    are the same either way.
    """
    specs = []
    for sim in ("sim1", "sim2"):
        if f"{sim}_tube" in runs:
            specs += _sim_figures(sim, runs, scenarios, facts)
    if workers is None:
        workers = min(_FIGURE_WORKERS, os.cpu_count() or 1)
    infos = []
    if progress is not None:
        progress(FIGURES_TASK, 0, len(specs))
    for path, (_, desc, paper_fig, _render) in zip(
        _render_all(specs, out_dir, workers), specs, strict=True
    ):
        infos.append(FigureInfo(path, desc, paper_fig))
        if progress is not None:
            progress(FIGURES_TASK, len(infos), len(specs))
    return infos


_FIGURE_WORKERS = 2
"""Default figure processes: the 21 figures of the demo take 4.8 s in one
process (matplotlib, 0.1-0.6 s each) and 2.5-2.6 s in two (this 2-core
machine)."""

_PENDING: list = []
"""The figure specs a forked worker draws from (inherited, not pickled)."""


def _render_spec(args: tuple[int, Path]) -> Path:
    """Draw figure ``i`` of :data:`_PENDING` (in a forked worker)."""
    i, out_dir = args
    name, _, _, render = _PENDING[i]
    return Path(render(out_dir / name))


def _render_all(specs: list, out_dir: Path, workers: int) -> Iterator[Path]:
    """Paths of the drawn figures, in the order of ``specs`` (the workers draw
    ahead; each path comes once its figure and those before it are done)."""
    if workers <= 1 or len(specs) <= 1 or sys.platform != "linux":
        for name, _, _, render in specs:
            yield Path(render(out_dir / name))
        return
    _PENDING[:] = specs
    try:
        with multiprocessing.get_context("fork").Pool(min(workers, len(specs))) as pool:
            yield from pool.imap(_render_spec, [(i, out_dir) for i in range(len(specs))])
    finally:
        _PENDING.clear()
