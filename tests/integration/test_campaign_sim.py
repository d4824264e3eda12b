"""Campaign against the real simulator: the generator's promises, rerun alone, Dask.

About 15 s on the 2-core machine: one encounter per class flown without
avoidance, one clear encounter, and two two-encounter campaigns.
"""

from __future__ import annotations

import numpy as np
import pytest

from tubeavoid.campaign.config import CLASSES, CampaignConfig, GeneratorConfig
from tubeavoid.campaign.generator import generate_encounter
from tubeavoid.campaign.report import finalize
from tubeavoid.campaign.results import comparable
from tubeavoid.campaign.runner import run_campaign
from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate


@pytest.mark.parametrize("cls", CLASSES)
def test_generated_collision_courses_collide_without_avoidance(cls):
    cfg = GeneratorConfig(classes=(cls,), clear_fraction=0.0, n_obstacles=(2, 4))
    enc = generate_encounter(np.random.default_rng([2024, CLASSES.index(cls)]), 0, cfg)
    result = simulate(enc.scenario(), "none", seed=enc.sim_seed)
    assert result.outcome == "collision", enc.toml
    # seen early: the design's 2.5 s warning before the crossing, less the at most
    # (3 m radius + 0.4 m) / (3.4 + 6 m/s) = 0.4 s from first contact to the crossing
    detected = [t for t in result.first_detected_s() if t is not None]
    assert detected and result.collision_time_s - min(detected) >= 2.5 - 0.4 - 0.1


def test_clear_encounter_passes_clear_without_avoidance():
    cfg = GeneratorConfig(classes=("crossing",), clear_fraction=1.0)
    enc = generate_encounter(np.random.default_rng([2024, 99]), 0, cfg)
    result = simulate(enc.scenario(), "none", seed=enc.sim_seed)
    assert result.outcome == "goal_reached"
    assert result.separation.min() > 2.0
    # the kinematic design predicts the simulated closest approach
    assert result.separation.min() == pytest.approx(enc.designed_min_separation_m, abs=0.6)


def test_campaign_rows_match_a_run_of_the_encounter_file(tmp_path):
    config = CampaignConfig(n=1, seed=4, algorithms=("tube", "none"),
                            generator=GeneratorConfig(classes=("crossing",), clear_fraction=0.0))
    run = run_campaign(config, tmp_path, workers=2)
    assert run.ran == 3 and not any(r["error"] for r in run.rows)
    summary = finalize(tmp_path, config, run.rows)
    assert summary["none"]["collision_rate"] == 1.0
    row = next(r for r in run.rows if r["encounter_id"] == "enc-00000" and r["algorithm"] == "tube")
    alone = simulate(load_scenario(tmp_path / "encounters" / "enc-00000.toml"), "tube",
                     seed=row["seed"]).summary()
    assert alone["outcome"] == row["outcome"]
    assert alone["min_separation_m"] == row["min_separation_m"]
    assert alone["path_length_m"] == row["path_length_m"]
    ref = next(r for r in run.rows if r["encounter_id"] == "enc-00000"
               and r["algorithm"] == "straight")
    assert ref["outcome"] == "goal_reached"
    # obstacle-free straight flight: path a little short of the goal distance (0.5 m tolerance)
    assert ref["path_length_m"] == pytest.approx(ref["goal_distance_m"] - 0.5, abs=0.1)
    # the report links a replay of tube's closest approach, flown again from its file
    pytest.importorskip("plotly", reason="replays need the 'view' extra")
    finalize(tmp_path, config, run.rows, replays=True)
    report = (tmp_path / "report.md").read_text()
    href = "replays/enc-00000-tube.html"
    assert f"[{href}]({href})" in report and "closest approach" in report
    assert (tmp_path / href).stat().st_size > 1_000_000
    assert f"min separation {row['min_separation_m']:.2f} m" in report


def test_dask_and_local_pool_agree_on_real_runs(tmp_path):
    distributed = pytest.importorskip("distributed")
    config = CampaignConfig(n=1, seed=6, algorithms=("none",),
                            generator=GeneratorConfig(classes=("head_on",)))
    local = run_campaign(config, tmp_path / "local", workers=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_campaign(config, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert comparable(remote.rows) == comparable(local.rows)
    assert len(remote.rows) == 2
