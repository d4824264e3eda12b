"""The driver: fly the runs, save them, compare, draw, write the table; copy into docs/."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from tubeavoid.reproduce.compare import (
    ComparisonRow,
    aiming_point_rows,
    compare_run,
    source_window_rows,
)
from tubeavoid.reproduce.facts import Facts
from tubeavoid.reproduce.figures import make_figures
from tubeavoid.reproduce.markdown import render_markdown
from tubeavoid.reproduce.specs import (
    DOC_FIGURES,
    RUN_SPECS,
    RUN_TITLES,
    RUNS_HERE,
    FigureInfo,
    ProgressFn,
    ReproductionReport,
)
from tubeavoid.scenario import Scenario, load_scenario
from tubeavoid.sim import RunResult, simulate

MIN_DURATION_S = 0.5
"""Shortest override of the runs' duration, s: ten scans, enough for a first track."""


def validate_duration(duration_s: float) -> float:
    """Check a duration override (s): finite, from :data:`MIN_DURATION_S` to the scenarios' own.

    The reproduction compares with the paper's runs, which last as long as
    the packaged scenarios; the override only shortens them.

    Raises
    ------
    ValueError
        Naming the allowed range.
    """
    own = min(load_scenario(scen).duration_s for scen in {s for _, s, _ in RUN_SPECS})
    d = float(duration_s)
    if not (math.isfinite(d) and MIN_DURATION_S <= d <= own):
        raise ValueError(f"must be a number from {MIN_DURATION_S:g} to {own:g} s (the "
                         f"scenarios' own duration), got {duration_s!r}")
    return d


def _sim_progress(
    progress: ProgressFn | None, task: str, total: int
) -> Callable[[float], None] | None:
    """Turn the simulator's once-per-simulated-second callback into ``progress(task, ...)``."""
    if progress is None:
        return None
    done = 0
    progress(task, 0, total)

    def tick(_t: float) -> None:
        nonlocal done
        done += 1
        progress(task, done, total)

    return tick


def run_reproduction(
    out_dir: Path,
    duration_s: float | None = None,
    log: Callable[[str], None] = print,
    progress: ProgressFn | None = None,
    *,
    gif: bool = False,
) -> ReproductionReport:
    """Run Simulations I (tube, cone) and II (tube); write figures, runs and REPRODUCTION.md.

    Parameters
    ----------
    out_dir : Path
        Output folder (created if missing).
    duration_s : float, optional
        Overrides the scenarios' simulated duration, s (for quick looks and
        tests); events after it are reported as not reached.
    log : callable
        Receives one line per step.
    progress : callable, optional
        ``progress(task, done, total)``: each run as a task named by its log
        label (``"[1/3] sim1 tube"``, counting simulated seconds), then
        ``"figures"`` (counting figures). The CLI draws bars from it.
    gif : bool
        Also write ``sim2_animation.gif`` (top and side views over time;
        adds some 10-20 s).

    Returns
    -------
    ReproductionReport
        ``.figures`` (PNG paths), ``.table_path``, ``.events`` (comparison
        rows), ``.runs`` (name -> RunResult), and more.
    """
    if duration_s is not None:
        duration_s = validate_duration(duration_s)
    wall0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    base = {name: load_scenario(name) for name in ("sim1", "sim2")}
    scenarios: dict[str, Scenario] = {}
    for run, scen, _ in RUN_SPECS:
        sc = base[scen]
        scenarios[run] = sc if duration_s is None else dataclasses.replace(sc, duration_s=float(
            duration_s))
    runs: dict[str, RunResult] = {}
    files: dict[str, tuple[Path, Path]] = {}
    for i, (run, scen, alg) in enumerate(RUN_SPECS, 1):
        sc = scenarios[run]
        r = simulate(sc, alg, progress=_sim_progress(progress, f"[{i}/{len(RUN_SPECS)}] {scen} "
                                                     f"{alg}", int(round(sc.duration_s))))
        runs[run] = r
        npz = r.save(out_dir / f"{scen}-{alg}.npz")
        js = out_dir / f"{scen}-{alg}.json"
        js.write_text(json.dumps(r.summary(), indent=2) + "\n")
        files[run] = (npz, js)
        end = r.goal_time_s if r.goal_time_s is not None else r.collision_time_s
        when = f" at {end:.2f} s" if end is not None else f" at {r.t[-1]:.2f} s"
        log(f"[{i}/{len(RUN_SPECS)}] {scen} {alg}: {r.outcome}{when}, min separation "
            f"{float(r.separation.min()):.2f} m ({r.wall_time_s:.1f} s wall)")
    facts = {run: Facts(run, r, scenarios[run], base[run.split("_")[0]].duration_s)
             for run, r in runs.items()}
    rows: list[ComparisonRow] = []
    for run, r in runs.items():
        rows += compare_run(run, r, scenarios[run], base[run.split("_")[0]].duration_s)
    aiming = aiming_point_rows(runs, scenarios)
    sources = source_window_rows(runs["sim2_tube"]) if "sim2_tube" in runs else []
    infos = make_figures(out_dir, runs, scenarios, facts, progress)
    log(f"figures: {len(infos)} written to {out_dir}")
    if gif and "sim2_tube" in runs:
        from tubeavoid.viz.animation import animate_run

        path = animate_run(runs["sim2_tube"], out_dir / "sim2_animation.gif",
                           "Simulation II, bounding tube")
        infos.append(FigureInfo(path, "Animated top and side views of the flight.", "—"))
        log(f"animation: {path}")
    report = ReproductionReport(
        out_dir=out_dir, figures=[fi.path for fi in infos], figure_info=infos,
        table_path=out_dir / "REPRODUCTION.md", events=rows, aiming=aiming, sources=sources,
        runs=runs, run_files=files,
    )
    report.wall_time_s = time.perf_counter() - wall0
    report.table_path.write_text(render_markdown(report, scenarios, duration_s))
    n_expl = sum(1 for row in rows if row.explanation)
    log(f"table: {report.table_path} ({len(rows)} events, {n_expl} explained differences; "
        f"{report.wall_time_s:.1f} s)")
    index = write_index(out_dir, runs, scenarios, files, [fi.path for fi in infos], log)
    log(f"index: {index}")
    return report


def write_index(
    out_dir: Path,
    runs: dict[str, RunResult],
    scenarios: dict[str, Scenario],
    files: dict[str, tuple[Path, Path]],
    figures: Sequence[Path],
    log: Callable[[str], None] = lambda _m: None,
) -> Path:
    """Write ``index.html`` linking the table, a 3-D replay per run and the figures.

    The replays (``replays/<run>.html``, :func:`tubeavoid.viz.replay.write_replay`)
    need plotly (the ``view`` extra); without it the index links the table,
    the run files and the figures and says how to get the replays.

    Returns
    -------
    Path
        The ``index.html`` written.
    """
    from tubeavoid.viz.replay import write_index_html

    entries: list[tuple[str, str, str]] = [("Report", "REPRODUCTION.md", "REPRODUCTION.md")]
    try:
        import plotly  # noqa: F401

        from tubeavoid.viz.replay import write_replay
    except ImportError:
        write_replay = None
        log("replays skipped: plotly is not installed (pip install 'tubeavoid[view]')")
        entries.append(("Replays", "not written: install tubeavoid[view] and rerun",
                        "REPRODUCTION.md"))
    if write_replay is not None:
        (out_dir / "replays").mkdir(exist_ok=True)
        for run, r in runs.items():
            stem = files[run][0].stem
            write_replay(r, out_dir / "replays" / f"{stem}.html",
                         lidar=scenarios[run].params.sensor, title=RUN_TITLES[run])
            entries.append(("Replays (3-D, in the browser)", RUN_TITLES[run],
                            f"replays/{stem}.html"))
    for run, (npz, js) in files.items():
        entries.append(("Runs", f"{RUN_TITLES[run]}: summary (JSON)", js.name))
        entries.append(("Runs", f"{RUN_TITLES[run]}: result (npz, for tubeavoid view)", npz.name))
    for path in figures:
        entries.append(("Figures", path.name, path.name))
    return write_index_html(out_dir / "index.html", "tubeavoid: reproduction of the paper", entries)


_LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+\.png)\)")


def write_docs(out_dir: Path, docs_dir: Path,
               figures: Sequence[str] = DOC_FIGURES) -> list[Path]:
    """Copy REPRODUCTION.md and a subset of figures from a reproduction into ``docs_dir``.

    Figures go to ``docs_dir/figures``; links to them in the table are
    rewritten to ``figures/NAME.png``; links to figures not copied become
    plain text (so that no link is broken), and links to the run files
    (``.npz``, ``.json``) become plain text as well.

    Parameters
    ----------
    out_dir : Path
        Folder written by :func:`run_reproduction`.
    docs_dir : Path
        Destination (e.g. ``docs``).
    figures : sequence of str
        File names of the figures to copy.

    Returns
    -------
    list of Path
        Files written (the table first).

    Raises
    ------
    FileNotFoundError
        ``out_dir`` has no REPRODUCTION.md or lacks a requested figure.
    """
    out_dir, docs_dir = Path(out_dir), Path(docs_dir)
    table = out_dir / "REPRODUCTION.md"
    if not table.is_file():
        raise FileNotFoundError(f"{table} not found: run `tubeavoid reproduce` first")
    missing = [f for f in figures if not (out_dir / f).is_file()]
    if missing:
        raise FileNotFoundError(f"figures not found in {out_dir}: {', '.join(missing)}")
    fig_dir = docs_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    keep = set(figures)

    def link(m: re.Match) -> str:
        bang, text, target = m.groups()
        if target in keep:
            return f"{bang}[{text}](figures/{target})"
        return "" if bang else f"`{text}`"

    text = _LINK.sub(link, table.read_text())
    text = re.sub(r"\[(npz|json)\]\([^)]+\)", r"\1", text)
    text = text.replace(RUNS_HERE, "the runs of `tubeavoid reproduce` (not kept in docs/; rerun "
                        "it to get them and every figure)")
    written = [docs_dir / "REPRODUCTION.md"]
    written[0].write_text(text)
    for f in figures:
        written.append(Path(shutil.copy2(out_dir / f, fig_dir / f)))
    return written
