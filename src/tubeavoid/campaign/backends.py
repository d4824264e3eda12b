"""Where the runs execute: this process, a local process pool, or a Dask cluster.

Each backend takes the tasks and yields result rows as they finish; rows are
written by the campaign process only.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from tubeavoid.campaign.config import CampaignError
from tubeavoid.campaign.trial import Task, execute_task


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


def run_serial(tasks: Sequence[Task]) -> Iterator[dict[str, Any]]:
    for task in tasks:
        yield execute_task(task)


def run_pool(tasks: Sequence[Task], workers: int) -> Iterator[dict[str, Any]]:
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


def run_dask(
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


