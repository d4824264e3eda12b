"""Campaigns never report success over failures: errors, malformed rows, locks, extension.

Simulator-free trials (the kinematic straight flight) keep these fast; the
commands run in this process through ``tubeavoid.cli.main`` (exit codes as a
user sees them) or in a subprocess where two processes must meet.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tubeavoid.campaign.config import REFERENCE, CampaignConfig, CampaignError
from tubeavoid.campaign.folder import LOCK_FILE, FolderLock
from tubeavoid.campaign.results import ROW_FIELDS, read_results
from tubeavoid.campaign.runner import run_campaign, run_keys
from tubeavoid.campaign.trial import kinematic_trial
from tubeavoid.cli import main

HERE = Path(__file__).resolve().parent
KINEMATIC = "tubeavoid.campaign.trial:kinematic_trial"
FAILING = "test_campaign_hardening:failing_trial"
GATED = "test_campaign_hardening:gated_trial"


def failing_trial(encounter, algorithm, seed):
    """Every run fails, as a broken simulator would."""
    raise RuntimeError(f"simulator broke on {encounter.id}")


def gated_trial(encounter, algorithm, seed):
    """The kinematic trial, held until the file named by ``TUBEAVOID_TEST_GATE`` exists."""
    gate = Path(os.environ["TUBEAVOID_TEST_GATE"])
    deadline = time.monotonic() + 60
    while not gate.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    return kinematic_trial(encounter, algorithm, seed)


def _main(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("tubeavoid: error: ")
    return lines[0]


def _base(out: Path, n: int = 3, algorithms: str = "tube,none") -> list[str]:
    return ["campaign", "--n", str(n), "--seed", "4", "--algorithms", algorithms,
            "--out", str(out), "--workers", "1", "--quiet"]


# ----------------------------------------------------------- failed runs
def test_all_runs_failing_exits_3_and_counts_errors_then_a_rerun_retries_them(tmp_path, capsys):
    out = tmp_path / "c"
    rc, stdout, err = _main(capsys, *_base(out), "--trial", FAILING)
    assert rc == 3
    line = _one_error_line(err)
    assert "9 runs failed" in line and "rerun the same command to retry them" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["campaign"]["error_rows"] == {"tube": 3, "none": 3, REFERENCE: 3}
    assert summary["campaign"]["complete"] is False
    assert summary["tube"]["errors"] == 3 and summary["tube"]["n"] == 0
    table = stdout.splitlines()
    assert table[0].split()[-1] == "errors"
    assert table[1].split()[0] == "tube" and table[1].split()[-1] == "3"
    assert "INCOMPLETE: 9 runs failed" in (out / "report.md").read_text()

    # the rerun with a working trial runs every failed key again, once
    rc, stdout, err = _main(capsys, *_base(out), "--trial", KINEMATIC)
    assert rc == 0, err
    rows = read_results(out / "results.csv")
    assert len(rows) == 9 and all(r["outcome"] != "error" for r in rows)
    assert len({(r["encounter_id"], r["algorithm"]) for r in rows}) == 9
    summary = json.loads((out / "summary.json").read_text())
    assert summary["campaign"]["complete"] is True
    assert summary["tube"]["errors"] == 0 and summary["tube"]["n"] == 3


def test_error_rows_are_not_counted_as_done(tmp_path):
    config = CampaignConfig(n=2, seed=6, algorithms=("none",))
    first = run_campaign(config, tmp_path, workers=1, trial=failing_trial)
    assert first.errors == {"none": 2, REFERENCE: 2}
    calls = []

    def trial(encounter, algorithm, seed):
        calls.append((encounter.id, algorithm))
        return kinematic_trial(encounter, algorithm, seed)

    second = run_campaign(config, tmp_path, workers=1, trial=trial)
    assert second.resumed == 0 and second.retried == 4 and second.ran == 4
    assert len(calls) == 4 and second.errors == {}


# ------------------------------------------------------- malformed results
@pytest.mark.parametrize(
    ("column", "value", "expected"),
    [("designed_clear", "maybe", "expected true or false"),
     ("seed", "12abc", "invalid literal"),
     ("min_separation_m", "nan", "finite"),
     ("algorithm", "", "empty algorithm")],
)
def test_malformed_row_names_file_and_line(tmp_path, capsys, column, value, expected):
    out = tmp_path / "c"
    assert _main(capsys, *_base(out, n=2), "--trial", KINEMATIC)[0] == 0
    path = out / "results.csv"
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[list(ROW_FIELDS).index(column)] = value
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    rc, _, err = _main(capsys, *_base(out, n=2), "--trial", KINEMATIC)
    assert rc == 2
    line = _one_error_line(err)
    assert f"{path}, line 4" in line and expected in line
    # nothing was appended or dropped
    assert path.read_text().splitlines() == lines


def test_row_with_missing_cells_names_the_line(tmp_path):
    run_campaign(CampaignConfig(n=1, seed=2, algorithms=("none",)), tmp_path, workers=1,
                 trial=kinematic_trial)
    path = tmp_path / "results.csv"
    path.write_text(path.read_text() + "enc-00000,head_on\n")
    with pytest.raises(CampaignError, match=r"results.csv, line 4: 2 cells, expected 23"):
        read_results(path)


# ------------------------------------------------------------------ locking
def test_two_campaigns_at_once_one_runs_the_other_exits_2(tmp_path):
    out = tmp_path / "c"
    gate = tmp_path / "go"
    env = {**os.environ, "TUBEAVOID_TEST_GATE": str(gate), "PYTHONPATH": os.pathsep.join(
        [str(HERE), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "tubeavoid", *_base(out, n=4), "--trial", GATED]
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "results.csv").exists():
            assert first.poll() is None, first.stderr.read()
            assert time.monotonic() < deadline
            time.sleep(0.02)
        # the first campaign waits at the gate while the second tries to start
        second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
        assert first.poll() is None
    finally:
        gate.touch()
        rc_first = first.wait(timeout=120)
    assert second.returncode == 2
    line = _one_error_line(second.stderr)
    assert "is in use by another campaign" in line and f"pid {first.pid}" in line
    assert rc_first == 0, first.stderr.read()
    rows = read_results(out / "results.csv")
    keys = [(r["encounter_id"], r["algorithm"]) for r in rows]
    assert len(keys) == len(set(keys)) == 4 * 3


def test_a_lock_left_by_a_dead_campaign_is_taken_over(tmp_path):
    config = CampaignConfig(n=1, seed=2, algorithms=("none",))
    run_campaign(config, tmp_path, workers=1, trial=kinematic_trial)
    (tmp_path / "results.csv").unlink()
    (tmp_path / LOCK_FILE).write_text("pid 999999999 on elsewhere\n")
    run = run_campaign(config, tmp_path, workers=1, trial=kinematic_trial)
    assert run.ran == 2
    assert (tmp_path / LOCK_FILE).read_text().startswith(f"pid {os.getpid()} ")


def test_a_held_lock_refuses_a_second_runner(tmp_path):
    config = CampaignConfig(n=1, seed=2, algorithms=("none",))
    tmp_path.mkdir(exist_ok=True)
    with FolderLock(tmp_path):
        with pytest.raises(CampaignError, match="in use by another campaign"):
            run_campaign(config, tmp_path, workers=1, trial=kinematic_trial)
    assert not (tmp_path / "results.csv").exists()


# ---------------------------------------------------------------- extension
def test_a_larger_n_runs_only_the_new_encounters(tmp_path):
    small = CampaignConfig(n=6, seed=9, algorithms=("tube", "none"))
    large = CampaignConfig(n=9, seed=9, algorithms=("tube", "none"))
    first = run_campaign(small, tmp_path, workers=1, trial=kinematic_trial)
    calls = []

    def trial(encounter, algorithm, seed):
        calls.append(encounter.id)
        return kinematic_trial(encounter, algorithm, seed)

    second = run_campaign(large, tmp_path, workers=1, trial=trial)
    per_encounter = len(run_keys(large))
    assert second.resumed == 6 * per_encounter and second.ran == 3 * per_encounter
    assert sorted(set(calls)) == ["enc-00006", "enc-00007", "enc-00008"]
    # the first six encounters' rows are those of the first run, byte for byte in the file
    assert [r for r in second.rows if r["encounter_id"] < "enc-00006"] == first.rows
    assert json.loads((tmp_path / "campaign.json").read_text())["config"]["n"] == 9
    assert len(list((tmp_path / "encounters").iterdir())) == 9
    # the extended campaign equals one run at n = 9 from the start
    fresh = run_campaign(large, tmp_path / "fresh", workers=1, trial=kinematic_trial)
    drop = {"wall_time_s"}
    assert ([{k: v for k, v in r.items() if k not in drop} for r in second.rows]
            == [{k: v for k, v in r.items() if k not in drop} for r in fresh.rows])
    # a smaller n is refused: the folder holds more encounters
    with pytest.raises(CampaignError, match="holds a campaign of 9 encounters"):
        run_campaign(small, tmp_path, workers=1, trial=kinematic_trial)


def test_extending_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "c"
    assert _main(capsys, *_base(out, n=6, algorithms="none"), "--trial", KINEMATIC)[0] == 0
    rc, _, err = _main(capsys, *_base(out, n=9, algorithms="none"), "--trial", KINEMATIC)
    assert rc == 0
    assert "12 rows were there, 6 run now" in err
    assert json.loads((out / "summary.json").read_text())["none"]["n"] == 9


# ---------------------------------------------------------- lost Dask worker
def dying_trial(encounter, algorithm, seed):
    if encounter.index == 2:
        os._exit(3)  # the worker process dies, as under the OOM killer
    return kinematic_trial(encounter, algorithm, seed)


def test_lost_dask_worker_keeps_the_rows_and_the_folder_resumes(tmp_path):
    distributed = pytest.importorskip("distributed")
    import dask

    config = CampaignConfig(n=4, seed=3, algorithms=("none",))
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as cluster:
        with pytest.raises(CampaignError, match="the Dask cluster failed.*rerun the same"):
            run_campaign(config, tmp_path, scheduler=cluster.scheduler_address,
                         trial=dying_trial)
    kept = read_results(tmp_path / "results.csv")
    assert all(r["encounter_id"] != "enc-00002" for r in kept)
    resumed = run_campaign(config, tmp_path, workers=1, trial=kinematic_trial)
    assert resumed.resumed == len(kept) and len(resumed.rows) == 8
