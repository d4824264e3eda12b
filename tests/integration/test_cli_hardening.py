"""User errors at the command line: rc 2, one line on stderr, no traceback, before any work.

Outputs are checked before anything is simulated (the simulator is replaced
by one that fails the test if called); flag bounds come from the parameters;
scheduler problems end in one line; progress without a terminal is a plain
line, and ``--quiet`` silences it.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import tubeavoid.reproduce.run
import tubeavoid.sim
from tubeavoid.cli import main
from tubeavoid.params import MAX_LATENCY_S, FaultParams

KINEMATIC = "tubeavoid.campaign.trial:kinematic_trial"


def _no_simulation(*args, **kwargs):
    raise AssertionError("a simulation ran although the command should have failed first")


@pytest.fixture
def no_sim(monkeypatch):
    monkeypatch.setattr(tubeavoid.sim, "simulate", _no_simulation)
    monkeypatch.setattr(tubeavoid.reproduce.run, "simulate", _no_simulation)


def _main(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("tubeavoid: error: ")
    return lines[0]


def _unwritable(tmp_path: Path, kind: str) -> Path:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder\n")
    return blocker if kind == "existing file" else blocker / "sub" / "out"


COMMANDS = {
    "run": ["run", "sim1", "--quiet"],
    "reproduce": ["reproduce", "--quiet"],
    "demo": ["demo", "--quiet"],
    "campaign": ["campaign", "--n", "2", "--workers", "1", "--trial", KINEMATIC, "--quiet"],
    "sweep": ["sweep", "--fault", "latency", "--levels", "0,0.1", "--n", "2", "--workers", "1",
              "--trial", KINEMATIC, "--quiet"],
}


@pytest.mark.parametrize("kind", ["existing file", "path under a file"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_unwritable_out_fails_before_any_work(tmp_path, capsys, no_sim, command, kind):
    out = _unwritable(tmp_path, kind)
    rc, stdout, err = _main(capsys, *COMMANDS[command], "--out", str(out))
    assert rc == 2 and stdout == ""
    line = _one_error_line(err)
    # click's own check (an existing file) or ours: either names the flag and the path
    assert "--out" in line and str(out) in line
    assert "is a file" in line or "cannot write there" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_folder_without_permission_fails_before_any_work(tmp_path, capsys, no_sim, command):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    try:
        rc, _, err = _main(capsys, *COMMANDS[command], "--out", str(locked / "out"))
    finally:
        locked.chmod(0o700)
    assert rc == 2 and "permission denied" in _one_error_line(err)


def test_run_into_a_file_name_taken_by_a_folder(tmp_path, capsys, no_sim):
    (tmp_path / "sim1-tube-safe.json").mkdir()  # the default algorithm's file
    rc, _, err = _main(capsys, "run", "sim1", "--quiet", "--out", str(tmp_path))
    assert rc == 2 and "cannot write sim1-tube-safe.json: it is a folder" in _one_error_line(err)


# ----------------------------------------------------------------- flag bounds
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e9", "0.1", "20.5"])
def test_reproduce_duration_out_of_bounds(tmp_path, capsys, no_sim, value):
    rc, _, err = _main(capsys, "reproduce", "--duration", value, "--out", str(tmp_path / "r"))
    assert rc == 2
    line = _one_error_line(err)
    assert line.startswith("tubeavoid: error: --duration: must be a number from 0.5 to 20 s")
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    ("flag", "value", "field"),
    [("--latency", "1e9", "latency_s"), ("--clutter", "100000000", "clutter_points"),
     ("--latency", "10.5", "latency_s"), ("--clutter", "1000001", "clutter_points")],
)
@pytest.mark.parametrize("command", ["campaign", "sweep"])
def test_fault_flags_have_the_parameters_bounds(tmp_path, capsys, flag, value, field, command):
    # the flag's message is the parameter group's own: the bound lives in params.py only
    number = int(value) if field == "clutter_points" else float(value)
    with pytest.raises(ValueError) as params_error:
        FaultParams(**{field: number})
    args = [*COMMANDS[command], flag, value, "--out", str(tmp_path / "c")]
    rc, _, err = _main(capsys, *args)
    assert rc == 2
    line = _one_error_line(err)
    assert f"'{flag}'" in line and str(params_error.value) in line
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(
    ("flag", "value", "field"),
    [("--goal-distance", "30,1e9", "goal_distance_m"), ("--duration", "1e9", "duration_s"),
     ("--duration", "nan", "duration_s"), ("--speed", "1,1e6", "speed_mps"),
     ("--radius", "1,1e308", "radius_m"), ("--obstacles", "2,1000", "n_obstacles"),
     ("--n", "1000000", "n")],
)
def test_generator_flags_are_bounded_before_any_work(tmp_path, capsys, flag, value, field):
    from tubeavoid.campaign.config import LIMITS, MAX_ENCOUNTERS

    rc, _, err = _main(capsys, *COMMANDS["campaign"], flag, value, "--out", str(tmp_path / "c"))
    assert rc == 2
    line = _one_error_line(err)
    assert line.startswith(f"tubeavoid: error: {flag}: {field}: ")
    top = MAX_ENCOUNTERS if field == "n" else LIMITS.get(field, (None, ""))[0]
    if top is not None and value != "nan":
        assert f"at most {top:g}" in line
    assert not (tmp_path / "c").exists()


def test_fault_flags_take_values_at_the_bound(tmp_path, capsys):
    rc, _, err = _main(capsys, *COMMANDS["campaign"], "--n", "1", "--algorithms", "none",
                       "--latency", str(MAX_LATENCY_S), "--out", str(tmp_path / "c"))
    assert rc == 0, err


# ------------------------------------------------------------------- scheduler
@pytest.mark.parametrize("address", ["notanaddress", "tcp://127.0.0.1:9", "tcp://host:port"])
def test_bad_or_unreachable_scheduler_is_one_line_and_quick(tmp_path, address):
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "tubeavoid", "campaign", "--n", "1", "--scheduler", address,
         "--trial", KINEMATIC, "--out", str(tmp_path / "c"), "--quiet"],
        capture_output=True, text=True, timeout=60,
    )
    elapsed = time.monotonic() - t0
    assert proc.returncode == 2
    line = _one_error_line(proc.stderr)
    assert address in line
    # a Dask client left behind would hang 20 s at exit and print a traceback
    assert elapsed < 15.0
    assert not (tmp_path / "c" / "results.csv").exists()


@pytest.fixture(params=["silent", "garbage"])
def odd_peer(request):
    """A TCP port where something that is not a Dask scheduler answers (or keeps silent)."""
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()
    conns = []

    def serve() -> None:
        server.settimeout(0.1)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            conns.append(conn)
            if request.param == "garbage":
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n" + bytes(range(256)) * 8)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join()
    for conn in conns:
        conn.close()
    server.close()


def test_a_peer_that_is_not_a_scheduler_is_one_line_and_quick(tmp_path, odd_peer):
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "tubeavoid", "campaign", "--n", "1", "--scheduler", odd_peer,
         "--trial", KINEMATIC, "--out", str(tmp_path / "c"), "--quiet"],
        capture_output=True, text=True, timeout=60,
    )
    elapsed = time.monotonic() - t0
    assert proc.returncode == 2
    assert f"no Dask scheduler answers at {odd_peer}" in _one_error_line(proc.stderr)
    # a silent peer used to keep the Dask client waiting for ever
    assert elapsed < 15.0


# -------------------------------------------------------------------- progress
def _campaign_proc(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tubeavoid", "campaign", "--n", "3", "--algorithms", "none",
         "--workers", "1", "--trial", KINEMATIC, "--out", str(out), *extra],
        capture_output=True, text=True, timeout=120,
    )


def test_progress_without_a_terminal_is_a_plain_line(tmp_path):
    proc = _campaign_proc(tmp_path / "c")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert lines, "no progress line"
    last = lines[-1]
    assert last.startswith("tubeavoid: campaign: 6/6 runs, ") and " runs/s, done (" in last
    assert "\r" not in proc.stderr  # no bar redraws


def test_quiet_silences_progress(tmp_path):
    proc = _campaign_proc(tmp_path / "c", "--quiet")
    assert proc.returncode == 0 and proc.stderr == ""
    assert "collision rate" in proc.stdout


def test_run_progress_line_and_quiet(tmp_path):
    free = tmp_path / "free.toml"
    free.write_text('name = "free"\nduration_s = 3.0\n[uav]\nposition = [0.0, 0.0, 0.0]\n'
                    "goal = [30.0, 0.0, 0.0]\n")
    loud = subprocess.run([sys.executable, "-m", "tubeavoid", "run", str(free), "-a", "none"],
                          capture_output=True, text=True, timeout=120)
    assert loud.returncode == 0, loud.stderr
    # three simulated seconds of three: the completed task prints its line
    assert loud.stderr.splitlines()[-1].startswith("tubeavoid: free/none: 3/3 sim s, ")
    quiet = subprocess.run([sys.executable, "-m", "tubeavoid", "run", str(free), "-a", "none",
                            "--quiet"], capture_output=True, text=True, timeout=120)
    assert quiet.returncode == 0 and quiet.stderr == ""
