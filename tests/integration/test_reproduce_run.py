"""run_reproduction on a shortened horizon: runs, figures, table, docs subset."""

from __future__ import annotations

import json
import re

import pytest

from tubeavoid.reproduce import DOC_FIGURES, RUN_SPECS, run_reproduction, write_docs
from tubeavoid.sim import RunResult

EXPECTED_FIGURES = {
    "sim1_trajectory_3d.png", "sim1_trajectory_views.png", "sim1_attitude.png",
    "sim1_body_rates.png", "sim1_body_velocity.png", "sim1_speed.png", "sim1_separation.png",
    "sim1_kalman.png", "sim1_tube_construction.png", "sim1_cone_candidates.png",
    "sim2_trajectory_3d.png", "sim2_trajectory_views.png", "sim2_attitude.png",
    "sim2_body_rates.png", "sim2_body_velocity.png", "sim2_speed.png", "sim2_separation.png",
    "sim2_kalman_obstacle1.png", "sim2_cluster_management.png", "sim2_tube_first_decision.png",
    "sim2_tube_all_tracks.png",
}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    lines: list[str] = []
    PROGRESS.clear()
    rep = run_reproduction(out, duration_s=6.0, log=lines.append,
                           progress=lambda *a: PROGRESS.append(a))
    return rep, out, lines


PROGRESS: list[tuple[str, int, int]] = []
"""The ``progress(task, done, total)`` calls of the fixture's reproduction."""


def test_progress_callback(report):
    calls = PROGRESS
    assert calls
    tasks = list(dict.fromkeys(task for task, _, _ in calls))
    assert tasks == ["[1/3] sim1 tube", "[2/3] sim1 cone", "[3/3] sim2 tube", "figures"]
    for task in tasks:
        done = [d for t, d, _ in calls if t == task]
        totals = {n for t, _, n in calls if t == task}
        assert done[0] == 0 and done == sorted(done)
        # 6 simulated seconds per run; one call per figure
        assert totals == ({21} if task == "figures" else {6})
        assert done[-1] == (21 if task == "figures" else 6)


def test_runs_saved_and_shortened(report):
    rep, out, _ = report
    assert set(rep.runs) == {name for name, _, _ in RUN_SPECS}
    for name, scen, alg in RUN_SPECS:
        r = rep.runs[name]
        assert r.t[-1] <= 6.0 + 1e-9
        loaded = RunResult.load(out / f"{scen}-{alg}.npz")
        assert loaded.t.size == r.t.size and loaded.algorithm == alg
        summary = json.loads((out / f"{scen}-{alg}.json").read_text())
        assert summary["scenario"] == scen and summary["algorithm"] == alg


def test_log_lines(report):
    _, _, lines = report
    assert lines[0].startswith("[1/3] sim1 tube: ")
    assert lines[1].startswith("[2/3] sim1 cone: ")
    assert lines[2].startswith("[3/3] sim2 tube: ")
    assert any(line.startswith("figures: ") for line in lines)


def test_figures_written(report):
    rep, out, _ = report
    names = {p.name for p in rep.figures}
    assert names == EXPECTED_FIGURES
    for p in rep.figures:
        assert p.parent == out and p.stat().st_size > 10_000


def test_table_rows_and_links(report):
    rep, out, _ = report
    text = rep.table_path.read_text()
    assert rep.table_path == out / "REPRODUCTION.md"
    for target in re.findall(r"\]\(([^)]+)\)", text):
        assert (out / target).is_file(), target
    goal = next(r for r in rep.events if r.run == "sim1_tube" and r.key == "goal")
    assert goal.ours is None and "shortened to 6.00 s" in goal.explanation
    det = next(r for r in rep.events if r.run == "sim1_tube" and r.key == "detected")
    assert det.ours == pytest.approx(rep.runs["sim1_tube"].first_detected_s()[0])
    assert f"{det.ours:.2f} s" in text
    assert "Shortened runs" in text


def test_write_docs_subset(report, tmp_path):
    _, out, _ = report
    written = write_docs(out, tmp_path / "docs")
    table = (tmp_path / "docs" / "REPRODUCTION.md").read_text()
    assert {p.name for p in written[1:]} == set(DOC_FIGURES)
    targets = re.findall(r"\]\(([^)]+)\)", table)
    assert targets and all(t.startswith("figures/") for t in targets)
    for t in targets:
        assert (tmp_path / "docs" / t).is_file()
    assert "`sim1_attitude.png`" in table  # not copied: named, not linked


def test_aiming_points_and_source_windows(report):
    import numpy as np

    rep, _, _ = report
    assert {a["run"] for a in rep.aiming} == {"sim1_tube", "sim1_cone"}
    for a in rep.aiming:
        r = rep.runs[a["run"]]
        g = int(np.argmax(r.dec_avoid))
        assert a["ours_time_s"] == pytest.approx(r.dec_t[g])
        assert np.allclose(a["ours_point"], r.dec_aiming[g])
        assert a["distance_m"] == pytest.approx(
            float(np.linalg.norm(np.subtract(a["ours_point"], a["paper_point"]))))
    end = rep.runs["sim2_tube"].dec_t[-1]
    for w in rep.sources:
        assert sum(w["counts"].values()) == w["n"]
        if w["end_s"] <= end:  # windows inside the shortened run: one decision per 0.05 s
            assert w["n"] == pytest.approx((w["end_s"] - w["start_s"]) / 0.05, abs=1)
        elif w["start_s"] > end:
            assert w["n"] == 0 and w["agree"] is None


def test_index_links_a_replay_per_run_the_table_and_every_figure(report):
    pytest.importorskip("plotly", reason="the replays need the 'view' extra")
    rep, out, lines = report
    html = (out / "index.html").read_text()
    assert any(line.startswith("index: ") for line in lines)
    assert 'href="REPRODUCTION.md"' in html
    for _, scen, alg in RUN_SPECS:
        replay = out / "replays" / f"{scen}-{alg}.html"
        assert replay.stat().st_size > 1_000_000  # plotly inlined: opens offline
        assert f'href="replays/{scen}-{alg}.html"' in html
        assert f'href="{scen}-{alg}.npz"' in html
    for name in EXPECTED_FIGURES:
        assert f'href="{name}"' in html


def test_figures_drawn_in_worker_processes_equal_those_drawn_here(report, tmp_path):
    import dataclasses

    from tubeavoid.reproduce.facts import Facts
    from tubeavoid.reproduce.figures import _sim_figures
    from tubeavoid.scenario import load_scenario

    rep, out, _ = report  # drawn by make_figures' default: two forked workers on Linux
    base = {name: load_scenario(name) for name in ("sim1", "sim2")}
    scenarios = {run: dataclasses.replace(base[scen], duration_s=6.0)
                 for run, scen, _ in RUN_SPECS}
    facts = {run: Facts(run, r, scenarios[run], base[run.split("_")[0]].duration_s)
             for run, r in rep.runs.items()}
    specs = _sim_figures("sim1", rep.runs, scenarios, facts)
    for name, _, _, render in (specs[0], specs[-1]):  # 3-D trajectory, cone candidates
        mine = render(tmp_path / name)
        assert mine.read_bytes() == (out / name).read_bytes(), name
