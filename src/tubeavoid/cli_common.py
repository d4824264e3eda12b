"""What every command of the CLI shares: user errors, the algorithm list, output checks, progress.

Imports only click (and tqdm, on a terminal, when a bar is drawn), so that
``tubeavoid --help`` stays fast.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import click

EXIT_USER_ERROR = 2
"""Exit code of a user error (bad scenario, option, or output folder)."""
EXIT_RUNS_FAILED = 3
"""Exit code of a campaign or sweep that finished but in which some runs errored."""

PROGRESS_INTERVAL_S = 5.0
"""Seconds between two plain progress lines when stderr is not a terminal."""


class UserError(click.ClickException):
    """A mistake of the user's: printed as one line, exit code 2."""

    exit_code = EXIT_USER_ERROR

    def show(self, file: Any = None) -> None:
        """Print the one-line message on stderr."""
        click.echo(f"tubeavoid: error: {self.format_message()}", err=True)


# ------------------------------------------------------------------ algorithms
def algorithm_names() -> tuple[str, ...]:
    """The guidance algorithms a run or campaign may fly, from the one list the library keeps.

    Imported on first use: the registry imports the guidance laws, which take
    a few tenths of a second to import.
    """
    from tubeavoid.guidance.registry import ALGORITHMS

    return tuple(ALGORITHMS)


class AlgorithmChoice(click.Choice):
    """``click.Choice`` over :func:`algorithm_names`, resolved when first needed."""

    name = "choice"

    def __init__(self) -> None:
        super().__init__((), case_sensitive=True)

    @property
    def choices(self) -> tuple[str, ...]:  # type: ignore[override]
        """The algorithm names."""
        return algorithm_names()

    @choices.setter
    def choices(self, _value: Any) -> None:
        pass


# ---------------------------------------------------------------- output checks
def unwritable_reason(path: Path) -> str | None:
    """Why ``path`` cannot be (or become) a writable folder, or None if it can.

    Nothing is created: an existing path must be a folder we may write into;
    a missing one needs its nearest existing ancestor to be such a folder.
    """
    if path.exists():
        if not path.is_dir():
            return "exists and is not a folder"
        if not os.access(path, os.W_OK | os.X_OK):
            return "permission denied"
        return None
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"{str(parent)!r} is a file, not a folder"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"permission denied in {str(parent)!r}"
    return None


def check_out(out: str, option: str = "--out") -> Path:
    """``out`` as a Path, or a :class:`UserError` naming ``option`` when it cannot be written."""
    path = Path(out)
    reason = unwritable_reason(path)
    if reason is not None:
        raise UserError(f"{option} {out!r}: cannot write there: {reason}")
    return path


def make_out_dir(out: str, option: str = "--out") -> Path:
    """Check ``out`` (see :func:`check_out`) and create it."""
    path = check_out(out, option)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {out!r}: cannot create the folder: {exc.strerror}") from None
    return path


# -------------------------------------------------------------------- progress
def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class Progress:
    """Progress on stderr: tqdm bars on a terminal, plain lines otherwise, nothing if quiet.

    Call it as ``progress(task, done, total)`` (the library's progress
    callbacks); a new ``task`` starts a new bar. Without a terminal a line
    ``tubeavoid: TASK: DONE/TOTAL UNIT, RATE UNIT/s, ETA ...`` is printed at
    most every ``interval_s`` seconds, and once when a task completes.

    Parameters
    ----------
    unit : str or callable
        Unit of the counts, or ``unit(task) -> str``.
    quiet : bool
        Print nothing.
    interval_s : float
        Seconds between two plain lines.
    stream : file, optional
        Default ``sys.stderr``.
    """

    def __init__(self, unit: Any = "", quiet: bool = False,
                 interval_s: float = PROGRESS_INTERVAL_S, stream: TextIO | None = None) -> None:
        self._unit = unit
        self.quiet = quiet
        self.interval_s = interval_s
        self._stream = stream
        self._task: str | None = None
        self._bar: Any = None
        self._t0 = 0.0
        self._done0 = 0
        self._last = -math.inf

    @property
    def stream(self) -> TextIO:
        """Where progress goes (looked up late, for test runners that swap stderr)."""
        return self._stream if self._stream is not None else sys.stderr

    def _tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def unit(self, task: str) -> str:
        """The unit of ``task``'s counts."""
        return self._unit(task) if callable(self._unit) else self._unit

    def __call__(self, task: str, done: int, total: int) -> None:
        """Report ``done`` of ``total`` for ``task``."""
        if self.quiet:
            return
        now = time.monotonic()
        if task != self._task:
            self.close()
            self._task, self._t0, self._done0, self._last = task, now, done, now
            if self._tty():
                from tqdm import tqdm

                self._bar = tqdm(total=total, initial=done, desc=task, unit=self.unit(task),
                                 file=self.stream, leave=False, dynamic_ncols=True)
            return
        if self._bar is not None:
            if self._bar.total != total:
                self._bar.total = total
            self._bar.update(done - self._bar.n)
            return
        if done >= total or now - self._last >= self.interval_s:
            self._last = now
            self.stream.write(self._line(task, done, total, now) + "\n")
            self.stream.flush()

    def _line(self, task: str, done: int, total: int, now: float) -> str:
        unit = self.unit(task)
        elapsed = now - self._t0
        rate = (done - self._done0) / elapsed if elapsed > 0 else math.nan
        eta = (total - done) / rate if rate > 0 else math.inf
        tail = "done" if done >= total else f"ETA {_duration(eta)}"
        rate_txt = f"{rate:.2f} {unit}/s" if math.isfinite(rate) else "rate ?"
        return (f"tubeavoid: {task}: {done}/{total} {unit}, {rate_txt}, {tail} "
                f"({_duration(elapsed)} elapsed)")

    def close(self) -> None:
        """End the current bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        self._task = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def first_run_notice(quiet: bool) -> Callable[[], None]:
    """What a job says on stderr when numba's cache turns out to be fresh
    (for :func:`tubeavoid.warmup.prepare_kernels`); nothing with ``--quiet``."""

    def notice() -> None:
        if not quiet:
            click.echo("tubeavoid: first run: numba compiles the kernels once and caches "
                       "them (10-20 s)", err=True)

    return notice
