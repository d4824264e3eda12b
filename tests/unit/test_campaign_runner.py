"""Campaign runner: rows, resume after an interruption, manifest, pool and Dask backends.

These use simulator-free trial functions (the kinematic straight flight), so
that the bookkeeping is tested apart from the physics.
"""

from __future__ import annotations

import json
import os

import pytest

from tubeavoid.campaign.config import REFERENCE, CampaignConfig, CampaignError, GeneratorConfig
from tubeavoid.campaign.results import ROW_FIELDS, comparable, format_row, read_results
from tubeavoid.campaign.runner import run_campaign
from tubeavoid.campaign.trial import kinematic_trial

CONFIG = CampaignConfig(n=6, seed=5, algorithms=("tube", "none"))


class Stop(BaseException):
    """Stands for a kill: not an Exception, so the runner does not turn it into a row."""


def counting_trial(limit: int | None):
    calls = []

    def trial(encounter, algorithm, seed):
        if limit is not None and len(calls) >= limit:
            raise Stop
        calls.append((encounter.id, algorithm))
        return kinematic_trial(encounter, algorithm, seed)

    return trial, calls


def failing_trial(encounter, algorithm, seed):
    if algorithm == "tube":
        raise ValueError("guidance exploded\nsecond line")
    return kinematic_trial(encounter, algorithm, seed)


def test_rows_one_per_encounter_and_algorithm(tmp_path):
    run = run_campaign(CONFIG, tmp_path / "c", workers=1, trial=kinematic_trial)
    keys = [(r["encounter_id"], r["algorithm"]) for r in run.rows]
    assert len(keys) == len(set(keys)) == 6 * 3
    assert {a for _, a in keys} == {"tube", "none", REFERENCE}
    assert run.ran == 18 and run.resumed == 0
    out = tmp_path / "c"
    assert sorted(p.name for p in (out / "encounters").iterdir()) == [
        f"enc-{i:05d}.toml" for i in range(6)]
    manifest = json.loads((out / "campaign.json").read_text())
    assert manifest["config"]["n"] == 6 and manifest["config"]["algorithms"] == ["tube", "none"]
    by_key = {(r["encounter_id"], r["algorithm"]): r for r in run.rows}
    for enc in run.encounters:
        none = by_key[(enc.id, "none")]
        ref = by_key[(enc.id, REFERENCE)]
        assert none["seed"] == enc.sim_seed == by_key[(enc.id, "tube")]["seed"]
        # the kinematic flight collides exactly on the designed collision courses
        assert none["collided"] is (not enc.clear)
        assert ref["outcome"] == "goal_reached" and ref["min_separation_m"] is None
        assert ref["path_length_m"] == pytest.approx(enc.goal_distance_m, abs=1e-3)


def test_interrupted_campaign_resumes_without_loss_or_repeat(tmp_path):
    full = run_campaign(CONFIG, tmp_path / "full", workers=1, trial=kinematic_trial)

    trial, calls = counting_trial(limit=7)
    with pytest.raises(Stop):
        run_campaign(CONFIG, tmp_path / "cut", workers=1, trial=trial)
    csv_path = tmp_path / "cut" / "results.csv"
    assert len(read_results(csv_path)) == 7
    # a kill in the middle of a write leaves a torn last line
    with csv_path.open("a") as fh:
        fh.write(format_row(full.rows[-1])[:25])

    trial2, calls2 = counting_trial(limit=None)
    resumed = run_campaign(CONFIG, tmp_path / "cut", workers=1, trial=trial2)
    assert resumed.resumed == 7 and resumed.ran == 11
    assert not set(calls) & set(calls2)
    assert comparable(resumed.rows) == comparable(full.rows)
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 1 + 18
    assert all(line.count(",") == len(ROW_FIELDS) - 1 for line in lines)

    # a complete campaign started again runs nothing
    trial3, calls3 = counting_trial(limit=None)
    again = run_campaign(CONFIG, tmp_path / "cut", workers=1, trial=trial3)
    assert again.ran == 0 and calls3 == []


def test_other_arguments_are_refused(tmp_path):
    out = tmp_path / "c"
    run_campaign(CampaignConfig(n=2, seed=1, algorithms=("none",)), out, workers=1,
                 trial=kinematic_trial)
    for other in (
        CampaignConfig(n=2, seed=2, algorithms=("none",)),
        CampaignConfig(n=2, seed=1, algorithms=("none", "tube")),
        CampaignConfig(n=2, seed=1, algorithms=("none",),
                       generator=GeneratorConfig(clear_fraction=0.5)),
    ):
        with pytest.raises(CampaignError, match="other arguments"):
            run_campaign(other, out, workers=1, trial=kinematic_trial)
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "results.csv").write_text("x\n")
    with pytest.raises(CampaignError, match="no campaign.json"):
        run_campaign(CONFIG, stray, workers=1, trial=kinematic_trial)


def test_failed_runs_become_error_rows(tmp_path):
    run = run_campaign(CampaignConfig(n=2, seed=3, algorithms=("tube", "none")), tmp_path,
                       workers=1, trial=failing_trial)
    tube = [r for r in run.rows if r["algorithm"] == "tube"]
    assert all(r["outcome"] == "error" for r in tube)
    assert all(r["error"] == "ValueError: guidance exploded second line" for r in tube)
    assert all(r["outcome"] != "error" for r in run.rows if r["algorithm"] != "tube")


def dying_trial(encounter, algorithm, seed):
    if algorithm == "tube" and encounter.index == 1:
        os._exit(3)  # a worker killed by the OOM killer, say
    return kinematic_trial(encounter, algorithm, seed)


def test_dead_worker_stops_the_campaign_cleanly(tmp_path):
    config = CampaignConfig(n=3, seed=3, algorithms=("tube", "none"))
    with pytest.raises(CampaignError, match="worker process died"):
        run_campaign(config, tmp_path, workers=2, trial=dying_trial)
    done = read_results(tmp_path / "results.csv")
    assert len(done) < 9
    # the rows written are good: a resume with a healthy trial completes the campaign
    resumed = run_campaign(config, tmp_path, workers=1, trial=kinematic_trial)
    assert resumed.resumed == len(done) and len(resumed.rows) == 9


def test_csv_round_trip_keeps_types(tmp_path):
    run = run_campaign(CampaignConfig(n=2, seed=8, algorithms=("none",)), tmp_path, workers=1,
                       trial=kinematic_trial)
    back = read_results(tmp_path / "results.csv")
    assert back == run.rows
    r = back[0]
    assert isinstance(r["designed_clear"], bool) and isinstance(r["seed"], int)
    assert isinstance(r["goal_distance_m"], float)
    assert r["error"] == ""


def test_read_results_repairs_a_torn_line(tmp_path):
    run_campaign(CampaignConfig(n=1, seed=8, algorithms=("none",)), tmp_path, workers=1,
                 trial=kinematic_trial)
    path = tmp_path / "results.csv"
    good = path.read_bytes()
    path.write_bytes(good + b"enc-00009,cross")
    assert len(read_results(path)) == 2
    assert path.read_bytes().endswith(b"cross")
    read_results(path, repair=True)
    assert path.read_bytes() == good


def test_process_pool_gives_the_same_rows(tmp_path):
    config = CampaignConfig(n=4, seed=12, algorithms=("cone", "none"))
    serial = run_campaign(config, tmp_path / "s", workers=1, trial=kinematic_trial)
    pooled = run_campaign(config, tmp_path / "p", workers=2, trial=kinematic_trial)
    assert comparable(pooled.rows) == comparable(serial.rows)
    assert (tmp_path / "s" / "encounters" / "enc-00003.toml").read_bytes() == (
        tmp_path / "p" / "encounters" / "enc-00003.toml").read_bytes()


def test_dask_gives_the_same_rows_as_the_local_pool(tmp_path):
    distributed = pytest.importorskip("distributed")
    config = CampaignConfig(n=3, seed=13, algorithms=("tube", "none"))
    local = run_campaign(config, tmp_path / "local", workers=1, trial=kinematic_trial)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_campaign(config, tmp_path / "dask", scheduler=cluster.scheduler_address,
                              trial=kinematic_trial)
    assert remote.ran == 9
    assert comparable(remote.rows) == comparable(local.rows)


def test_unreachable_scheduler_is_a_campaign_error(tmp_path):
    pytest.importorskip("distributed")
    with pytest.raises(CampaignError, match="cannot connect"):
        run_campaign(CampaignConfig(n=1, seed=1, algorithms=("none",)), tmp_path,
                     scheduler="tcp://127.0.0.1:9", trial=kinematic_trial,
                     scheduler_timeout_s=1.0)


@pytest.mark.parametrize(
    "kwargs",
    [{"n": 0, "seed": 1}, {"n": 2, "seed": -1}, {"n": 2, "seed": 1, "algorithms": ()},
     {"n": 2, "seed": 1, "algorithms": ("tube", "tube")},
     {"n": 2, "seed": 1, "algorithms": ("rrt",)}],
)
def test_invalid_campaign_config(kwargs):
    with pytest.raises(ValueError):
        CampaignConfig(**kwargs)
