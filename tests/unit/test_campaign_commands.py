"""The ``campaign`` and ``sweep`` commands: outputs, user errors, kill and resume.

The commands run with the hidden ``--trial`` option set to simulator-free
trials, so the tests exercise the command and the runner, not the physics.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from tubeavoid.campaign import generator
from tubeavoid.campaign.config import CampaignConfig
from tubeavoid.campaign.results import comparable, read_results
from tubeavoid.campaign.runner import run_campaign
from tubeavoid.campaign.trial import kinematic_trial
from tubeavoid.cli_campaign import campaign, sweep

KINEMATIC = "tubeavoid.campaign.trial:kinematic_trial"
HERE = Path(__file__).resolve().parent


def slow_trial(encounter, algorithm, seed):
    """The kinematic trial, slowed down so that a campaign can be killed midway."""
    time.sleep(0.03)
    return kinematic_trial(encounter, algorithm, seed)


@click.group()
def group() -> None:
    """The commands as cli.py registers them."""


group.add_command(campaign)
group.add_command(sweep)


def _invoke(args):
    return CliRunner().invoke(group, args, catch_exceptions=False)


def test_campaign_writes_everything(tmp_path):
    out = tmp_path / "c"
    res = _invoke(["campaign", "--n", "5", "--seed", "2", "--algorithms", "tube,none",
                   "--out", str(out), "--workers", "1", "--trial", KINEMATIC,
                   "--latency", "0.05", "--clutter", "3"])
    assert res.exit_code == 0, res.output
    assert "collision rate" in res.output
    for name in ("campaign.json", "results.csv", "summary.json", "report.md",
                 "encounters.csv", "min_separation_cdf.png", "collision_rates.png",
                 "overheads.png"):
        assert (out / name).is_file(), name
    assert len(list((out / "encounters").glob("enc-*.toml"))) == 5
    summary = json.loads((out / "summary.json").read_text())
    for alg in ("tube", "none"):
        s = summary[alg]
        for key in ("collision_rate", "collision_rate_ci95", "margin_violation_rate",
                    "goal_reached_rate", "min_separation_m", "time_overhead_s",
                    "path_overhead_m", "nuisance_rate", "n", "by_class"):
            assert key in s, key
        assert s["n"] == 5
        assert s["min_separation_m"]["median"] is not None
    assert summary["campaign"]["faults"]["latency_s"] == 0.05
    assert summary["campaign"]["complete"] is True
    text = (out / "encounters" / "enc-00000.toml").read_text()
    assert "latency_s = 0.05" in text and "clutter_points = 3" in text
    assert "![minimum separation](min_separation_cdf.png)" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algorithms", "tube,rrt"], "rrt"),
        (["--algorithms", "tube,tube"], "once"),
        (["--speed", "5,1"], "LOW <= HIGH"),
        (["--classes", "spiral"], "head_on"),
        (["--n", "0"], "--n"),
        (["--scan-dropout", "1"], "--scan-dropout"),
        (["--trial", "no.such:thing"], "cannot import"),
    ],
)
def test_bad_options_exit_2_with_one_line(tmp_path, args, message):
    res = CliRunner().invoke(group, ["campaign", "--out", str(tmp_path / "x"), *args])
    assert res.exit_code == 2
    assert message in res.output
    assert "Traceback" not in res.output


def test_impossible_design_is_a_user_error_that_leaves_no_manifest(tmp_path, monkeypatch):
    out = tmp_path / "c"
    res = CliRunner().invoke(group, ["campaign", "--n", "1", "--out", str(out),
                                     "--min-warning", "30", "--trial", KINEMATIC])
    assert res.exit_code == 2
    assert "must exceed min_warning_s" in res.output
    # rules that only the draws can break: a smaller attempt budget keeps this fast
    monkeypatch.setattr(generator, "_RESTARTS", 2)
    monkeypatch.setattr(generator, "_ATTEMPTS_PER_OBSTACLE", 20)
    res = CliRunner().invoke(group, ["campaign", "--n", "1", "--out", str(out),
                                     "--speed", "0.1,0.2", "--classes", "head_on",
                                     "--trial", KINEMATIC])
    assert res.exit_code == 2
    assert "no draw met the design rules" in res.output
    assert not (out / "campaign.json").exists()


def test_mismatched_folder_is_refused_in_one_line(tmp_path):
    out = str(tmp_path / "c")
    base = ["campaign", "--n", "2", "--algorithms", "none", "--out", out, "--workers", "1",
            "--trial", KINEMATIC]
    assert _invoke([*base, "--seed", "1"]).exit_code == 0
    res = CliRunner().invoke(group, [*base, "--seed", "2"])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert lines == [lines[0]] and "other arguments (differs in seed)" in lines[0]


def test_sweep_runs_a_campaign_per_level(tmp_path):
    out = tmp_path / "s"
    res = _invoke(["sweep", "--fault", "latency", "--levels", "0,0.1", "--n", "3",
                   "--algorithms", "tube,none", "--out", str(out), "--workers", "1",
                   "--trial", KINEMATIC])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["fault"] == "latency" and doc["parameter"] == "faults.latency_s"
    assert doc["levels"] == [0.0, 0.1]
    assert [p["level"] for p in doc["results"]["tube"]] == [0.0, 0.1]
    for p in doc["results"]["none"]:
        assert p["n"] == 3
        lo, hi = p["collision_rate_ci95"]
        assert lo <= p["collision_rate"] <= hi
    assert (out / "sweep_latency.png").is_file()
    sub = json.loads((out / "latency-0.1" / "campaign.json").read_text())
    assert sub["config"]["faults"]["latency_s"] == 0.1
    # the same encounters at every level: only the fault differs
    a = (out / "latency-0" / "encounters" / "enc-00001.toml").read_text()
    b = (out / "latency-0.1" / "encounters" / "enc-00001.toml").read_text()
    assert a != b and a.split("[[obstacles]]", 1)[1] == b.split("[[obstacles]]", 1)[1]


def test_sweep_rejects_bad_levels(tmp_path):
    for fault, levels in (("clutter", "0,2.5"), ("scan-dropout", "0,1"), ("latency", "x")):
        res = CliRunner().invoke(group, ["sweep", "--fault", fault, "--levels", levels,
                                         "--out", str(tmp_path / "s"), "--trial", KINEMATIC])
        assert res.exit_code == 2, (fault, res.output)


def test_killed_campaign_resumes_to_the_uninterrupted_rows(tmp_path):
    config = CampaignConfig(n=16, seed=21, algorithms=("tube", "none"))
    reference = run_campaign(config, tmp_path / "ref", workers=1, trial=kinematic_trial)

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "tubeavoid", "campaign", "--n", "16", "--seed", "21",
           "--algorithms", "tube,none", "--out", str(out), "--workers", "2",
           "--trial", "test_campaign_commands:slow_trial"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(HERE), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    csv_path = out / "results.csv"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if csv_path.exists() and len(csv_path.read_text().splitlines()) > 8:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.02)
        else:
            pytest.fail("no rows written in time")
        os.killpg(proc.pid, signal.SIGKILL)  # the campaign and its worker processes
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    partial = read_results(csv_path)
    assert 8 <= len(partial) < 48

    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    rows = read_results(csv_path)
    keys = [(r["encounter_id"], r["algorithm"]) for r in rows]
    assert len(keys) == len(set(keys)) == 48
    assert comparable(rows) == comparable(reference.rows)
    assert "resumed" in res.stderr


def test_cli_class_names_are_the_generators():
    from tubeavoid.campaign.config import CLASSES
    from tubeavoid.cli_campaign import CLASS_NAMES

    assert CLASS_NAMES == CLASSES


def test_fault_names_are_the_scenario_keys_they_set():
    """One name for one thing: reports and sweeps name the scenario key."""
    import dataclasses as _dc

    from tubeavoid.campaign.config import FAULT_SCENARIO_KEYS, FaultConfig
    from tubeavoid.cli_campaign import _scenario_key
    from tubeavoid.scenario import PARAM_TABLES

    fields = {f.name for f in _dc.fields(FaultConfig)}
    assert set(FAULT_SCENARIO_KEYS) <= fields
    for key in FAULT_SCENARIO_KEYS.values():
        table, name = key.split(".")
        assert name in {f.name for f in _dc.fields(PARAM_TABLES[table])}, key
    assert _scenario_key("faults", "point_dropout_prob") == "sensor.dropout_prob"
    assert _scenario_key("faults", "range_noise_std_m") == "sensor.range_noise_std_m"
    assert _scenario_key("generator", "maneuvering_fraction") == "generator.maneuvering_fraction"
    # a configured fault lands on that key of the encounters' parameters
    p = FaultConfig(point_dropout_prob=0.3, range_noise_std_m=0.1).encounter_params()
    assert p.sensor.dropout_prob == 0.3 and p.sensor.range_noise_std_m == 0.1
