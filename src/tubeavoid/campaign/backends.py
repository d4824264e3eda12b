"""Where the runs execute: this process, a local process pool, or a Dask cluster.

Each backend takes the tasks and yields result rows as they finish; rows are
written by the campaign process only.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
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


SCHEDULER_PROBE_S = 3.0
"""Longest wait for the scheduler's port to answer before a campaign gives up, s."""


def check_scheduler(address: str, timeout_s: float = SCHEDULER_PROBE_S) -> None:
    """Fail fast on a malformed or unreachable ``tcp://`` / ``tls://`` scheduler address.

    The port is probed with a plain TCP connection (at most
    :data:`SCHEDULER_PROBE_S`), before Dask is imported: a Dask client that
    cannot connect takes tens of seconds to give up.

    Raises
    ------
    CampaignError
        One line: the address is not ``[tcp://]HOST:PORT``, or nothing answers there.
    """
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme not in ("tcp", "tls"):
        return  # other transports (inproc, ucx, ws): left to Dask
    host, colon, port = rest.rpartition(":")
    host = host.strip("[]")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise CampaignError(
            f"scheduler {address!r} is not an address of the form tcp://HOST:PORT"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=min(timeout_s,
                                                                     SCHEDULER_PROBE_S)):
            pass
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise CampaignError(
            f"cannot connect to the Dask scheduler at {address}: {reason}"
        ) from None
    _check_identity(address, min(timeout_s, SCHEDULER_PROBE_S))


def _check_identity(address: str, timeout_s: float) -> None:
    """Ask the peer who it is (Dask's ``identity`` call) within ``timeout_s``.

    Whatever answers on the port must be a Dask scheduler: a silent peer
    would keep a Dask client waiting forever, and one that sends other bytes
    makes it fail in odd ways.
    """
    import asyncio

    try:
        asyncio.get_running_loop()
        return  # inside an event loop (a notebook, say): leave the check to the client
    except RuntimeError:
        pass
    try:
        from distributed.core import rpc
    except ImportError:
        raise CampaignError(
            "--scheduler needs Dask distributed: pip install 'tubeavoid[parallel]'"
        ) from None

    async def identity() -> Any:
        peer = rpc(address, timeout=timeout_s)
        try:
            return await asyncio.wait_for(peer.identity(), timeout_s)
        finally:
            await peer.close_rpc()

    try:
        who = asyncio.run(identity())
    except Exception as exc:  # noqa: BLE001 - whatever the peer did, one line for the user
        reason = " ".join(str(exc).split())[:200]
        raise CampaignError(
            f"no Dask scheduler answers at {address} within {timeout_s:g} s "
            f"({type(exc).__name__}{': ' + reason if reason else ''})"
        ) from None
    kind = who.get("type") if isinstance(who, dict) else None
    if kind != "Scheduler":
        raise CampaignError(f"{address} is a Dask {kind or 'peer'}, not a scheduler")


def _connect(client_class: Any, address: str, timeout_s: float) -> Any:
    """A Dask client of the scheduler at ``address``, or a one-line :class:`CampaignError`.

    A client whose connection failed is closed here with a short timeout:
    left to the garbage collector, its ``__del__`` would wait twice the
    connect timeout and print a traceback at exit. Anything may answer on a
    port (a proxy, another service), so every failure is caught.
    """
    client = client_class.__new__(client_class)
    try:
        client.__init__(address, timeout=timeout_s, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - whatever the peer sent, one line for the user
        _abandon(client)
        reason = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise CampaignError(
            f"cannot connect to the Dask scheduler at {address}: {type(exc).__name__}: {reason}"
        ) from None
    return client


def _abandon(client: Any) -> None:
    """Close a half-made client quickly and keep its ``__del__`` from closing it again."""
    try:
        client.close(timeout=1)
    except Exception:  # noqa: BLE001, S110 - nothing more to do with it
        pass
    client.__class__ = _Closed


class _Closed:
    """What an abandoned client becomes: an object without ``__del__``."""


def run_dask(
    tasks: Sequence[Task], address: str, timeout_s: float
) -> Iterator[dict[str, Any]]:
    """Run the tasks on a Dask cluster; a lost worker or scheduler is a :class:`CampaignError`.

    Every task catches its own exceptions (:func:`execute_task`), so a future
    that fails is the cluster's failure, not the run's.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise CampaignError(
            "--scheduler needs Dask distributed: pip install 'tubeavoid[parallel]'"
        ) from None
    client = _connect(Client, address, timeout_s)
    futures = []
    try:
        futures = [client.submit(execute_task, t, pure=False) for t in tasks]
        for fut in as_completed(futures, loop=client.loop):
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, CommClosedError, ...
                raise CampaignError(
                    f"the Dask cluster failed ({type(exc).__name__}: "
                    f"{' '.join(str(exc).split())}); the rows written "
                    "so far are kept: rerun the same command to resume"
                ) from None
            yield row
    finally:
        try:
            client.cancel(futures)
        except Exception:  # noqa: BLE001, S110 - the cluster may be gone already
            pass
        try:
            client.close(timeout=timeout_s)
        except Exception:  # noqa: BLE001, S110
            pass
