"""The CLI as a user drives it: JSON contract, exit codes, one-line errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from tubeavoid.params import ControllerParams

PAPER_SIM1_DETECTION_S = 3.35


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tubeavoid", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


REQUIRED_KEYS = {
    "scenario", "algorithm", "outcome", "collided", "collision_time_s", "goal_time_s",
    "min_separation_m", "max_tilt_deg", "path_length_m", "sim_time_s", "wall_time_s",
    "obstacles", "tracks", "cl_cases",
}


@pytest.fixture(scope="module")
def sim1_none() -> dict:
    proc = _cli("run", "sim1", "--algorithm", "none", "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_run_json_is_one_object_with_the_contract_keys(sim1_none):
    assert REQUIRED_KEYS <= set(sim1_none)
    assert sim1_none["scenario"] == "sim1" and sim1_none["algorithm"] == "none"
    obs = sim1_none["obstacles"][0]
    assert {"index", "radius_m", "min_separation_m", "min_separation_time_s",
            "first_detected_s"} <= set(obs)


def test_sim1_straight_flight_is_a_collision_course(sim1_none):
    # eq. (4): the straight path enters r_s (radius + 2 m margin); at ~3.4 m/s it
    # also grazes the sphere itself (NOTES.md: 3.4 m/s grazes at ~5.6-5.7 s).
    assert sim1_none["min_separation_m"] < 2.0
    assert sim1_none["collided"] is True
    assert 5.4 <= sim1_none["collision_time_s"] <= 5.9
    det = sim1_none["obstacles"][0]["first_detected_s"]
    assert abs(det - PAPER_SIM1_DETECTION_S) <= 0.1


def test_obstacle_free_flight_reaches_goal(tmp_path):
    path = tmp_path / "free.toml"
    path.write_text(
        'name = "free"\nduration_s = 20.0\n[uav]\nposition = [0.0, 0.0, 0.0]\n'
        "goal = [30.0, 0.0, 0.0]\n"
    )
    proc = _cli("run", str(path), "--json", "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["outcome"] == "goal_reached"
    cruise = ControllerParams().cruise_speed_mps
    a_tilt = 9.80665 * math.tan(math.radians(ControllerParams().max_tilt_deg))
    # 30 m at cruise plus the least the tilt limit must lose accelerating (v / 2a)
    assert 30.0 / cruise + cruise / (2.0 * a_tilt) <= s["goal_time_s"] <= 30.0 / cruise + 1.5
    assert s["max_tilt_deg"] <= 20.5
    assert s["obstacles"] == [] and s["tracks"] == []
    assert s["algorithm"] == "tube-safe"  # the default
    assert (tmp_path / "out" / "free-tube-safe.npz").is_file()
    saved = json.loads((tmp_path / "out" / "free-tube-safe.json").read_text())
    assert saved["goal_time_s"] == s["goal_time_s"]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["run", "no-such-scenario"], "unknown scenario"),
        (["run", "missing.toml"], "no scenario file"),
    ],
)
def test_user_errors_exit_2_with_one_line(args, fragment):
    proc = _cli(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and fragment in lines[0]
    assert proc.stdout == ""


def test_malformed_file_names_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "bad"\nduration_s = 5.0\n[uav]\nposition = [0.0, 0.0]\ngoal = [1.0, 0.0, 0.0]\n'
    )
    proc = _cli("run", str(path))
    assert proc.returncode == 2
    assert "uav.position" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["run", "sim1", "--algorithm", "magic"],
        ["run"],
        ["run", "sim1", "--seed", "abc"],
        ["run", "sim1", "--seed", "-1"],
        ["no-such-command"],
        ["campaign", "--speed", "5"],
    ],
)
def test_usage_errors_exit_2_with_one_line(args):
    proc = _cli(*args)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("tubeavoid: error:")
    assert proc.stdout == ""


def test_out_of_range_parameter_is_a_user_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "bad"\nduration_s = 5.0\n[uav]\nposition = [0.0, 0.0, 0.0]\n'
        'goal = [1.0, 0.0, 0.0]\n[sim]\ndt_s = 0.0\n'
    )
    proc = _cli("run", str(path))
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("tubeavoid: error: sim.dt_s:")


def test_help_lists_commands():
    proc = _cli("--help")
    assert proc.returncode == 0
    for cmd in ("run", "demo", "reproduce", "scenarios"):
        assert cmd in proc.stdout


@pytest.mark.parametrize("args", [["scenarios"], ["run", "sim1", "--algorithm", "none", "--json"]])
def test_closed_stdout_is_not_an_error(args):
    """``tubeavoid scenarios | head -1``: a reader that goes away early gives
    exit 0 and nothing on stderr (the read end is closed before any write)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "tubeavoid", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert err == ""
