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
write, is cut off; any other malformed line is an error naming the file and
line), drops the rows of failed runs (``outcome = "error"``), runs the missing
keys and appends. The same arguments with a larger ``n`` extend a campaign:
encounter ``i`` does not depend on ``n``, so only the new encounters are flown.
A folder holding a campaign with other arguments, or more encounters, is
refused. ``campaign.lock`` (an OS lock held while a campaign runs) stops a
second campaign from writing the same folder.

Execution: a trial function ``trial(encounter, algorithm, seed) -> dict``
(navlie style; default :func:`simulate_trial`) is called for each key, in this
process (``workers=1``), in a local process pool (``spawn`` or ``forkserver``
context), or on a Dask distributed cluster (``scheduler=ADDRESS``). Rows are
written by this process only, one flushed line each.
"""


from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tubeavoid.campaign.backends import (
    check_scheduler,
    default_workers,
    run_dask,
    run_pool,
    run_serial,
)
from tubeavoid.campaign.config import REFERENCE, CampaignConfig, CampaignError
from tubeavoid.campaign.encounter import Encounter
from tubeavoid.campaign.folder import RESULTS_CSV, FolderLock, prepare_folder, write_encounters
from tubeavoid.campaign.generator import generate_encounters
from tubeavoid.campaign.results import ResultsWriter, read_results, rewrite_results, rows_by_key
from tubeavoid.campaign.trial import Task, Trial, simulate_trial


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
        Good rows already present when it started (not run again).
    retried : int
        Error rows dropped at the start and run again.
    """

    out_dir: Path
    encounters: list[Encounter]
    rows: list[dict[str, Any]]
    ran: int
    resumed: int
    retried: int = 0

    @property
    def errors(self) -> dict[str, int]:
        """Algorithm (and ``"straight"``) -> rows whose run failed (``outcome = "error"``)."""
        out: dict[str, int] = {}
        for r in self.rows:
            if r["outcome"] == "error":
                out[r["algorithm"]] = out.get(r["algorithm"], 0) + 1
        return out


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
        ``progress(done, total)`` after each row (and once at the start, with
        the rows already done); the CLI draws its progress from it.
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
        Folder problems (other arguments, a malformed ``results.csv`` line,
        another campaign holding the folder's lock), an unreachable
        scheduler, or a lost worker (the rows written so far are kept).
    """
    out = prepare_folder(out_dir, config, write=False)
    if scheduler is not None:
        check_scheduler(scheduler, scheduler_timeout_s)
    lock = FolderLock(out).acquire() if out.is_dir() else None
    try:
        if encounters is None:
            encounters = generate_encounters(config.n, config.seed, config.generator,
                                             config.faults)
        if lock is None:
            try:
                out.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise CampaignError(f"cannot create {out}: {exc.strerror}") from None
            lock = FolderLock(out).acquire()
        # checked again under the lock: another campaign may have started here meanwhile
        prepare_folder(out, config)
        write_encounters(encounters, out)
        return _run_locked(config, out, encounters, trial or simulate_trial, workers,
                           scheduler, scheduler_timeout_s, progress)
    finally:
        if lock is not None:
            lock.release()


def _run_locked(
    config: CampaignConfig,
    out: Path,
    encounters: list[Encounter],
    trial: Trial,
    workers: int | None,
    scheduler: str | None,
    scheduler_timeout_s: float,
    progress: Callable[[int, int], Any] | None,
) -> CampaignRun:
    csv_path = out / RESULTS_CSV
    present = read_results(csv_path, repair=True)
    good = [r for r in present if r["outcome"] != "error"]
    retried = len(rows_by_key(present)) - len(rows_by_key(good))
    if len(good) < len(present):
        rewrite_results(csv_path, good)
    done = rows_by_key(good)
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
        rows_iter = run_dask(tasks, scheduler, scheduler_timeout_s)
    elif (workers or default_workers()) <= 1 or len(tasks) <= 1:
        rows_iter = run_serial(tasks)
    else:
        rows_iter = run_pool(tasks, min(workers or default_workers(), len(tasks)))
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
    return CampaignRun(out, encounters, rows, ran, resumed, retried)
