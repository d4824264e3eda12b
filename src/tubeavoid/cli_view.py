"""The ``tubeavoid view`` command and the ``--html`` option of ``tubeavoid run``.

Imports only click at module level (``tubeavoid --help`` stays fast); the
replay writer and plotly are imported when a replay is written. Registered in
:mod:`tubeavoid.cli`::

    from tubeavoid.cli_view import html_option, view, write_run_html
    cli.add_command(view)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

__all__ = ["view", "html_option", "write_run_html"]

html_option = click.option(
    "--html", "html", type=click.Path(dir_okay=False), default=None,
    help="Also write an interactive 3-D replay of the run to this self-contained HTML file.",
)
"""Decorator adding ``--html FILE`` to a command (``tubeavoid run``)."""


def _user_error(message: str) -> click.ClickException:
    from tubeavoid.cli import UserError

    return UserError(message)


def _writer():
    try:
        import plotly  # noqa: F401
    except ImportError:
        raise _user_error(
            "the replay needs plotly: pip install 'tubeavoid[view]'"
        ) from None
    from tubeavoid.viz.replay import write_replay

    return write_replay


def write_run_html(result: Any, path: str | Path, scenario: Any = None, **kwargs: Any):
    """Write the replay of ``result`` to ``path`` (CLI errors on failure).

    Parameters
    ----------
    result : RunResult
    path : str or Path
        The ``.html`` file; its folder is created.
    scenario : Scenario, optional
        The run's scenario: its LiDAR parameters regenerate the scans (else
        they are looked up from ``result.meta["source"]``).
    **kwargs
        Passed to :func:`tubeavoid.viz.replay.write_replay`.

    Returns
    -------
    ReplayInfo
    """
    write_replay = _writer()
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lidar = None if scenario is None else scenario.params.sensor
        return write_replay(result, path, lidar=lidar, **kwargs)
    except OSError as exc:
        raise _user_error(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None


@click.command()
@click.argument("run_npz", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="HTML file to write [default: RUN_NPZ with the suffix .html].")
@click.option("--frame-rate", type=click.FloatRange(min=0.5, max=200.0), default=10.0,
              show_default=True, help="Frames per simulated second.")
@click.option("--max-points", type=click.IntRange(min=0), default=300, show_default=True,
              help="LiDAR points drawn per scan, at most.")
def view(run_npz: str, out: str | None, frame_rate: float, max_points: int) -> None:
    """Write an interactive 3-D replay of RUN_NPZ (a run saved by `tubeavoid run --out`).

    One self-contained HTML file: it opens offline in a browser, with a time
    slider, play buttons (0.5x, 1x, 4x real time), a 3-D view free to rotate
    and a separation plot with the run's events.
    """
    from tubeavoid.sim.result import RunResult

    src = Path(run_npz)
    if not src.is_file():
        raise _user_error(f"no run file {run_npz!r}")
    import zipfile

    if not zipfile.is_zipfile(src):
        raise _user_error(f"{run_npz!r} is not a run saved by tubeavoid (not an .npz archive)")
    try:
        result = RunResult.load(src)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise _user_error(f"{run_npz!r} is not a run saved by tubeavoid: {exc}") from None
    dest = Path(out) if out is not None else src.with_suffix(".html")
    info = write_run_html(result, dest, frame_rate_hz=frame_rate, max_scan_points=max_points)
    click.echo(
        f"wrote {info.path} ({info.size_bytes / 1e6:.1f} MB, {info.n_frames} frames, "
        f"{info.n_traces} traces; {info.scans_matching} of {info.scans_checked} regenerated "
        "scans match the logged point counts)"
    )
