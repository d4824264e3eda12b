"""Campaign runner: encounters x algorithms, in parallel, resumable.

A campaign folder holds::

    campaign.json        the manifest: every argument that shapes the results
    encounters/          one scenario file per encounter (enc-00000.toml, ...)
    encounters.csv       what each encounter was designed as
    results.csv          one row per (encounter, algorithm), appended as runs end
    summary.json, report.md, *.png   written at the end (see stats, report)

Besides the requested algorithms every encounter is flown once more as
``algorithm = "straight"``: the same start, goal and parameters without
obstacles, with the ``none`` algorithm (a real obstacle-free run). Its goal
time and path length are the baseline of the time and path overheads.

Resuming: rows are keyed by (encounter id, algorithm). A rerun with the same
arguments reads ``results.csv`` (a torn last line, left by a kill during a
write, is cut off), runs only the missing keys and appends. A folder holding a
campaign with other arguments is refused.

Execution: a trial function ``trial(encounter, algorithm, seed) -> dict``
(navlie style; default :func:`simulate_trial`) is called for each key, in this
process (``workers=1``), in a local process pool (``spawn`` or ``forkserver``
context), or on a Dask distributed cluster (``scheduler=ADDRESS``). Rows are
written by this process only, one flushed line each.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tubeavoid.campaign.generator import (
    Encounter,
    FaultConfig,
    GeneratorConfig,
    generate_encounters,
)

ALGORITHMS = ("tube", "cone", "none")
"""Algorithms a campaign may fly."""
REFERENCE = "straight"
"""Algorithm name of the obstacle-free straight-flight reference rows."""
MANIFEST_FORMAT = "tubeavoid-campaign/1"

Trial = Callable[[Encounter, str, int], dict[str, Any]]
"""``trial(encounter, algorithm, seed) -> metrics``: keys of :data:`METRIC_FIELDS`."""

# name -> type; order is the CSV column order
METRIC_FIELDS: dict[str, type] = {
    "outcome": str,
    "collided": bool,
    "collision_time_s": float,
    "goal_time_s": float,
    "min_separation_m": float,
    "max_tilt_deg": float,
    "path_length_m": float,
    "sim_time_s": float,
    "decisions": int,
    "avoid_decisions": int,
    "first_avoid_s": float,
    "last_avoid_s": float,
    "fallbacks": int,
}
"""Metrics a trial returns (missing ones are left empty)."""
ROW_FIELDS: dict[str, type] = {
    "encounter_id": str,
    "encounter_class": str,
    "designed_clear": bool,
    "algorithm": str,
    "seed": int,
    "n_obstacles": int,
    "goal_distance_m": float,
    "designed_min_separation_m": float,
    **METRIC_FIELDS,
    "error": str,
    "wall_time_s": float,
}
"""Columns of ``results.csv``, with their types."""
WALL_TIME_FIELDS = ("wall_time_s",)
"""Columns that differ between otherwise identical runs."""


class CampaignError(Exception):
    """A campaign folder or argument problem (the message is one line)."""


# --------------------------------------------------------------- configuration
@dataclass(frozen=True)
class CampaignConfig:
    """Everything that shapes a campaign's results (and nothing that does not).

    Attributes
    ----------
    n : int
        Number of encounters.
    seed : int
        Campaign seed (>= 0).
    algorithms : tuple of str
        Subset of :data:`ALGORITHMS`, in the order given.
    generator : GeneratorConfig
        Encounter generator parameters.
    faults : FaultConfig
        Sensor faults of every encounter.
    """

    n: int
    seed: int
    algorithms: tuple[str, ...] = ALGORITHMS
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        algorithms = tuple(self.algorithms)
        if not algorithms:
            raise ValueError("algorithms: give at least one")
        bad = [a for a in algorithms if a not in ALGORITHMS]
        if bad:
            raise ValueError(f"algorithms: unknown {', '.join(bad)} (choose from tube, cone, none)")
        if len(set(algorithms)) != len(algorithms):
            raise ValueError("algorithms: each may be given once")
        object.__setattr__(self, "algorithms", algorithms)
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ValueError(f"n: must be an integer >= 1, got {self.n!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: must be an integer >= 0, got {self.seed!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the manifest's ``config``)."""
        return {
            "n": self.n,
            "seed": self.seed,
            "algorithms": list(self.algorithms),
            "generator": self.generator.to_dict(),
            "faults": self.faults.to_dict(),
        }


# ------------------------------------------------------------------ the trial
def simulate_trial(encounter: Encounter, algorithm: str, seed: int) -> dict[str, Any]:
    """Fly the encounter with :func:`tubeavoid.sim.simulate`; return its metrics.

    The straight flight (``"none"``) skips perception: none of its metrics
    depends on the tracks, and its flight and scans are the same either way.
    """
    from tubeavoid.sim import simulate

    result = simulate(
        encounter.scenario(), algorithm=algorithm, seed=seed, perception=algorithm != "none"
    )
    return metrics_from_summary(result.summary())


def kinematic_trial(encounter: Encounter, algorithm: str, seed: int) -> dict[str, Any]:
    """A simulator-free trial: the kinematic straight flight, whatever the algorithm.

    For dry runs of the campaign machinery and for tests: deterministic, about
    a millisecond per run, and specific to each encounter (its obstacles'
    true motion against :func:`~tubeavoid.campaign.generator.straight_flight`
    sampled every 5 ms).
    """
    import numpy as np

    from tubeavoid.campaign.generator import (
        BODY_RADIUS_M,
        GeneratorConfig,
        straight_arrival_time,
        straight_flight,
    )

    scen = encounter.scenario()
    g = GeneratorConfig()
    cruise = scen.params.control.cruise_speed_mps
    distance = float(np.linalg.norm(scen.goal - scen.uav_position))
    t_goal = straight_arrival_time(distance, cruise, g.straight_accel_mps2, g.straight_lag_s)
    t = np.arange(0.0, min(t_goal, scen.duration_s) + 1e-9, scen.params.sim.dt_s)
    path, _ = straight_flight(t, distance, cruise, g.straight_accel_mps2, g.straight_lag_s)
    if scen.obstacles:
        sep = np.min(
            [np.linalg.norm(o.positions(t) - path, axis=1) - o.radius for o in scen.obstacles],
            axis=0,
        )
    else:
        sep = np.full(t.size, np.inf)
    hit = np.nonzero(sep < BODY_RADIUS_M)[0]
    end = int(hit[0]) if hit.size else t.size - 1
    min_sep = float(sep[: end + 1].min())
    return {
        "outcome": "collision" if hit.size else "goal_reached",
        "collided": bool(hit.size),
        "collision_time_s": round(float(t[end]), 3) if hit.size else None,
        "goal_time_s": None if hit.size else round(t_goal, 3),
        "min_separation_m": round(min_sep, 4) if np.isfinite(min_sep) else None,
        "max_tilt_deg": 0.0,
        "path_length_m": round(float(path[end, 0]) if hit.size else distance, 3),
        "sim_time_s": round(float(t[end]), 3),
        "decisions": 0,
        "avoid_decisions": 0,
        "first_avoid_s": None,
        "last_avoid_s": None,
        "fallbacks": 0,
    }


def metrics_from_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The :data:`METRIC_FIELDS` of a ``RunResult.summary()`` dict."""
    avoid = summary.get("avoidance", {})
    out = {k: summary.get(k) for k in METRIC_FIELDS if k in summary}
    for k in ("decisions", "avoid_decisions", "first_avoid_s", "last_avoid_s", "fallbacks"):
        out[k] = avoid.get(k)
    return out


@dataclass(frozen=True)
class Task:
    """One (encounter, algorithm) run, picklable for worker processes."""

    encounter: Encounter
    algorithm: str
    trial: Trial

    @property
    def key(self) -> tuple[str, str]:
        """``(encounter id, algorithm)``."""
        return (self.encounter.id, self.algorithm)


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task and build its result row (exceptions become an ``error`` row)."""
    enc = task.encounter
    t0 = time.perf_counter()
    error = ""
    try:
        if task.algorithm == REFERENCE:
            metrics = task.trial(enc.reference(), "none", enc.sim_seed)
        else:
            metrics = task.trial(enc, task.algorithm, enc.sim_seed)
    except Exception as exc:  # noqa: BLE001 - one failed run must not end a campaign
        metrics = {"outcome": "error"}
        error = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
    row: dict[str, Any] = {
        "encounter_id": enc.id,
        "encounter_class": enc.encounter_class,
        "designed_clear": enc.clear,
        "algorithm": task.algorithm,
        "seed": enc.sim_seed,
        "n_obstacles": 0 if task.algorithm == REFERENCE else len(enc.obstacles),
        "goal_distance_m": enc.goal_distance_m,
        "designed_min_separation_m": (
            None if task.algorithm == REFERENCE else enc.designed_min_separation_m
        ),
    }
    for k in METRIC_FIELDS:
        row[k] = metrics.get(k)
    row["error"] = error
    row["wall_time_s"] = round(time.perf_counter() - t0, 4)
    return row


# ------------------------------------------------------------------- csv i/o
def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    return str(value)


def _parse(text: str, kind: type) -> Any:
    if text == "":
        return "" if kind is str else None
    if kind is bool:
        return text == "true"
    if kind is int:
        return int(text)
    if kind is float:
        return float(text)
    return text


def format_row(row: dict[str, Any]) -> str:
    """One CSV line (with newline) of :data:`ROW_FIELDS`."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_format(row.get(k)) for k in ROW_FIELDS])
    return buf.getvalue()


def read_results(path: str | Path, repair: bool = False) -> list[dict[str, Any]]:
    """Rows of a ``results.csv``, typed; a torn last line is ignored.

    Parameters
    ----------
    path : path-like
        The file (missing: no rows).
    repair : bool
        Also cut the torn last line off the file, so that appends start on a
        fresh line.

    Raises
    ------
    CampaignError
        The header is not :data:`ROW_FIELDS`.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    cut = data.rfind(b"\n") + 1
    if cut < len(data) and repair:
        with path.open("r+b") as fh:
            fh.truncate(cut)
    text = data[:cut].decode("utf-8", errors="replace")
    lines = text.splitlines()
    if not lines:
        return []
    reader = csv.reader(lines)
    header = next(reader)
    if header != list(ROW_FIELDS):
        raise CampaignError(f"{path}: unexpected columns; not a results file of this version")
    rows = []
    for values in reader:
        if len(values) != len(ROW_FIELDS):
            continue
        rows.append({k: _parse(v, t) for (k, t), v in zip(ROW_FIELDS.items(), values, strict=True)})
    return rows


def rows_by_key(rows: Iterable[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Rows keyed by (encounter id, algorithm); the first row of a key wins."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:
        out.setdefault((r["encounter_id"], r["algorithm"]), r)
    return out


class ResultsWriter:
    """Appends rows to ``results.csv``, one flushed line each."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", encoding="utf-8", newline="")
        if new:
            self._fh.write(",".join(ROW_FIELDS) + "\n")
            self._fh.flush()

    def write(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to the OS, so a killed run loses nothing written."""
        self._fh.write(format_row(row))
        self._fh.flush()

    def close(self) -> None:
        """Flush and close."""
        self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------ manifest
def manifest(config: CampaignConfig) -> dict[str, Any]:
    """The ``campaign.json`` document of a campaign."""
    from tubeavoid import __version__

    return {"format": MANIFEST_FORMAT, "tubeavoid_version": __version__, "config": config.to_dict()}


def _diff_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff_keys(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def prepare_folder(out_dir: str | Path, config: CampaignConfig, write: bool = True) -> Path:
    """Create or reopen a campaign folder; check its manifest, or write it.

    With ``write=False`` only the checks are made (nothing is created), so a
    campaign whose encounters cannot be generated leaves no manifest behind.

    Raises
    ------
    CampaignError
        The folder holds a campaign made with other arguments, or results
        without a manifest, or cannot be written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise CampaignError(f"{str(out)!r} exists and is not a folder")
    path = out / "campaign.json"
    wanted = manifest(config)
    if path.exists():
        try:
            have = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise CampaignError(f"{path}: unreadable manifest ({exc})") from None
        if not isinstance(have, dict) or have.get("format") != MANIFEST_FORMAT:
            raise CampaignError(f"{path}: not a tubeavoid campaign manifest")
        diff = _diff_keys(have.get("config"), wanted["config"])
        if diff:
            raise CampaignError(
                f"{out} holds a campaign made with other arguments (differs in "
                f"{', '.join(diff)}); use another --out or the same arguments"
            )
        return out
    if (out / "results.csv").exists():
        raise CampaignError(f"{out} has results.csv but no campaign.json; refusing to mix runs")
    if not write:
        return out
    tmp = path.with_suffix(".json.tmp")
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(wanted, indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise CampaignError(f"cannot write {path}: {exc.strerror}") from None
    return out


def write_encounters(encounters: Sequence[Encounter], out_dir: str | Path) -> None:
    """Write ``encounters/*.toml`` (unchanged files are left alone) and ``encounters.csv``."""
    out = Path(out_dir)
    folder = out / "encounters"
    folder.mkdir(parents=True, exist_ok=True)
    for enc in encounters:
        path = folder / f"{enc.id}.toml"
        if not path.exists() or path.read_text(encoding="utf-8") != enc.toml:
            path.write_text(enc.toml, encoding="utf-8")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["encounter_id", "encounter_class", "designed_clear", "n_obstacles", "goal_distance_m",
         "designed_min_separation_m", "min_warning_s", "first_crossing_s", "kinds", "maneuvering",
         "sim_seed", "file"]
    )
    for enc in encounters:
        obs = enc.obstacles
        w.writerow(
            [enc.id, enc.encounter_class, _format(enc.clear), len(obs),
             _format(enc.goal_distance_m), _format(enc.designed_min_separation_m),
             _format(min(o.warning_s for o in obs)),
             _format(min(o.crossing_time_s for o in obs)),
             " ".join(o.kind for o in obs),
             _format(any(o.maneuvering for o in obs)), enc.sim_seed,
             f"encounters/{enc.id}.toml"]
        )
    (out / "encounters.csv").write_text(buf.getvalue(), encoding="utf-8")


# ------------------------------------------------------------------ backends
def _watch_parent(campaign_pid: int) -> None:
    """Worker initializer: exit when the campaign process dies (e.g. SIGKILL).

    A worker's parent is the campaign process (spawn) or the fork server,
    which exits with it (forkserver); either way the worker is re-parented.
    """
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)
            try:
                os.kill(campaign_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pragma: no cover - pid reused by another user
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def default_workers() -> int:
    """Cores this process may run on (the default ``workers``)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _mp_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _run_serial(tasks: Sequence[Task]) -> Iterator[dict[str, Any]]:
    for task in tasks:
        yield execute_task(task)


def _run_pool(tasks: Sequence[Task], workers: int) -> Iterator[dict[str, Any]]:
    """Process pool; at most ``2 * workers`` tasks in flight, so a stop cancels little."""
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=_mp_context(),
        initializer=_watch_parent,
        initargs=(os.getpid(),),
    )
    pending: set[Future] = set()
    queue = iter(tasks)
    try:
        for task in queue:
            pending.add(pool.submit(execute_task, task))
            if len(pending) >= 2 * workers:
                break
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
                nxt = next(queue, None)
                if nxt is not None:
                    pending.add(pool.submit(execute_task, nxt))
    except BrokenProcessPool:
        # raised by result() of a task whose worker died, or by submit() once
        # the pool is broken (a worker may die while a good result is handled)
        raise CampaignError(
            "a worker process died (out of memory or killed?); the rows written "
            "so far are kept: rerun the same command to resume"
        ) from None
    finally:
        pool.shutdown(wait=not pending, cancel_futures=True)


def _run_dask(
    tasks: Sequence[Task], address: str, timeout_s: float
) -> Iterator[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise CampaignError(
            "--scheduler needs Dask distributed: pip install 'tubeavoid[parallel]'"
        ) from None
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise CampaignError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None
    try:
        futures = [client.submit(execute_task, t, pure=False) for t in tasks]
        try:
            for fut in as_completed(futures, loop=client.loop):
                yield fut.result()
        finally:
            client.cancel(futures)
    finally:
        client.close()


# ------------------------------------------------------------------- driver
@dataclass
class CampaignRun:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    out_dir : Path
        The campaign folder.
    encounters : list of Encounter
    rows : list of dict
        Every row of ``results.csv`` (first row per key), in file order.
    ran : int
        Runs executed by this call.
    resumed : int
        Rows already present when it started.
    """

    out_dir: Path
    encounters: list[Encounter]
    rows: list[dict[str, Any]]
    ran: int
    resumed: int


def run_keys(config: CampaignConfig) -> tuple[str, ...]:
    """Algorithms flown per encounter: the requested ones, then the reference."""
    return (*config.algorithms, REFERENCE)


def run_campaign(
    config: CampaignConfig,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    trial: Trial | None = None,
    progress: Callable[[int, int], Any] | None = None,
    encounters: list[Encounter] | None = None,
    scheduler_timeout_s: float = 10.0,
) -> CampaignRun:
    """Run (or resume) a campaign into ``out_dir``.

    Parameters
    ----------
    config : CampaignConfig
        The campaign.
    out_dir : path-like
        Campaign folder (created; reopened to resume).
    workers : int, optional
        Local processes (default: the core count); 1 runs in this process.
    scheduler : str, optional
        Address of a Dask distributed scheduler; overrides ``workers``.
    trial : callable, optional
        ``trial(encounter, algorithm, seed) -> metrics`` (default
        :func:`simulate_trial`); must be picklable (a module-level function)
        for worker processes.
    progress : callable, optional
        ``progress(done, total)`` after each row (and once at the start).
    encounters : list of Encounter, optional
        Already generated encounters of ``config`` (saves regenerating).
    scheduler_timeout_s : float
        How long to try to reach the Dask scheduler, s.

    Returns
    -------
    CampaignRun

    Raises
    ------
    CampaignError
        Folder or scheduler problems.
    """
    out = prepare_folder(out_dir, config, write=False)
    if encounters is None:
        encounters = generate_encounters(config.n, config.seed, config.generator, config.faults)
    prepare_folder(out, config)
    write_encounters(encounters, out)
    csv_path = out / "results.csv"
    done = rows_by_key(read_results(csv_path, repair=True))
    trial = trial or simulate_trial
    tasks = [
        Task(enc, alg, trial)
        for enc in encounters
        for alg in run_keys(config)
        if (enc.id, alg) not in done
    ]
    total = len(encounters) * len(run_keys(config))
    resumed = total - len(tasks)
    if progress is not None:
        progress(resumed, total)
    if scheduler is not None:
        rows_iter = _run_dask(tasks, scheduler, scheduler_timeout_s)
    elif (workers or default_workers()) <= 1 or len(tasks) <= 1:
        rows_iter = _run_serial(tasks)
    else:
        rows_iter = _run_pool(tasks, min(workers or default_workers(), len(tasks)))
    ran = 0
    try:
        with ResultsWriter(csv_path) as writer:
            for row in rows_iter:
                writer.write(row)
                ran += 1
                if progress is not None:
                    progress(resumed + ran, total)
    finally:
        rows_iter.close()
    rows = list(rows_by_key(read_results(csv_path)).values())
    return CampaignRun(out, encounters, rows, ran, resumed)


def comparable(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows sorted by key with the wall-time columns removed (for equality tests)."""
    out = [{k: v for k, v in r.items() if k not in WALL_TIME_FIELDS} for r in rows]
    return sorted(out, key=lambda r: (r["encounter_id"], r["algorithm"]))


def config_replace(config: CampaignConfig, **changes: Any) -> CampaignConfig:
    """``dataclasses.replace`` for nested fields: ``faults__latency_s=0.1``."""
    groups: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    for key, value in changes.items():
        if "__" in key:
            group, name = key.split("__", 1)
            groups.setdefault(group, {})[name] = value
        else:
            top[key] = value
    for group, values in groups.items():
        top[group] = dataclasses.replace(getattr(config, group), **values)
    return dataclasses.replace(config, **top)
