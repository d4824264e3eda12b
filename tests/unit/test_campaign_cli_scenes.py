"""``tubeavoid campaign --ground-z`` and ``--classes urban`` (simulator-free
trials): the files carry the ground and the primitives, the summary reports
urban by class, and a bad range names its flag."""

from __future__ import annotations

import json

import click
from click.testing import CliRunner

from tubeavoid.cli_campaign import campaign
from tubeavoid.scenario import load_scenario

KINEMATIC = "tubeavoid.campaign.trial:kinematic_trial"


@click.group()
def group() -> None:
    """The campaign command as cli.py registers it."""


group.add_command(campaign)


def test_ground_and_urban_campaign(tmp_path):
    out = tmp_path / "u"
    res = CliRunner().invoke(group, [
        "campaign", "--n", "4", "--seed", "3", "--algorithms", "tube", "--classes",
        "urban,head_on", "--ground-z", "3,8", "--out", str(out), "--workers", "1",
        "--trial", KINEMATIC, "-q"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    config = json.loads((out / "campaign.json").read_text())["config"]["generator"]
    assert config["ground_z_m"] == [3.0, 8.0] and config["classes"] == ["urban", "head_on"]
    classes = set()
    for f in sorted((out / "encounters").glob("*.toml")):
        scen = load_scenario(str(f))
        assert 3.0 <= scen.ground.ground_z_m <= 8.0
        urban = "urban" in scen.description
        classes.add(urban)
        assert (len(scen.statics) > 1) == urban
    assert classes == {True, False}
    summary = json.loads((out / "summary.json").read_text())
    assert "urban" in summary["tube"]["by_class"]


def test_bad_ground_range_names_the_flag(tmp_path):
    res = CliRunner().invoke(group, ["campaign", "--n", "1", "--out", str(tmp_path / "x"),
                                     "--ground-z", "0.2,3", "--trial", KINEMATIC])
    assert res.exit_code == 2 and "--ground-z" in res.output
    res = CliRunner().invoke(group, ["campaign", "--n", "1", "--out", str(tmp_path / "y"),
                                     "--classes", "urbann", "--trial", KINEMATIC])
    assert res.exit_code == 2 and "urban" in res.output
