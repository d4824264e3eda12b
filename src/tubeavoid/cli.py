"""Command-line interface: parse, call the library, print, map errors to exit codes.

Exit codes: 0 success, 1 an unexpected internal error, 2 a user error (bad
scenario, bad option, unwritable output), 3 a campaign or sweep that finished
with failed runs (the ``error`` column of its ``results.csv``). Errors are one line on stderr,
without a traceback (set ``TUBEAVOID_DEBUG=1`` to see one).
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

import click

from tubeavoid.cli_common import (
    AlgorithmChoice,
    Progress,
    UserError,
    check_out,
    first_run_notice,
    make_out_dir,
)
from tubeavoid.cli_view import html_option


def _load(scenario: str):
    from tubeavoid.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(scenario)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None


def _sim_seconds(_task: str) -> str:
    return "sim s"


def _reproduction_unit(task: str) -> str:
    return "fig" if task == "figures" else "sim s"


QUIET = click.option("--quiet", "-q", is_flag=True,
                     help="No progress on stderr (bars on a terminal, else a line every few "
                     "seconds).")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="tubeavoid")
def cli() -> None:
    """Reactive collision avoidance for multirotor UAVs: the bounding-tube method.

    Simulates a hexacopter with a LiDAR among moving spheres, tracks them, and
    avoids them with the bounding tube (paper: Park, Cho, Lee, IEEE Access),
    the paper's previous collision-cone algorithm, or no avoidance.
    """


@cli.command()
@click.argument("scenario")
@click.option("--algorithm", "-a", type=AlgorithmChoice(), default="tube-safe", show_default=True,
              help="Guidance algorithm (the paper's is 'tube').")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed of the run's random generator (sensor noise, dropout, clutter).")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Folder for the run's result (.npz) and summary (.json).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@html_option
@QUIET
def run(scenario: str, algorithm: str, seed: int | None, out: str | None, as_json: bool,
        html: str | None, quiet: bool) -> None:
    """Fly SCENARIO (a packaged name such as sim1, or a TOML file) once."""
    from tubeavoid.sim import simulate

    if out is not None:
        check_out(out)
    scen = _load(scenario)
    out_dir = None if out is None else make_out_dir(out)
    stem = f"{scen.name}-{algorithm}"
    if out_dir is not None:
        for name in (f"{stem}.npz", f"{stem}.json"):
            if (out_dir / name).is_dir():
                raise UserError(f"--out {out!r}: cannot write {name}: it is a folder")
    from tubeavoid.warmup import prepare_kernels

    prepare_kernels((algorithm,), scenes=bool(scen.statics), notice=first_run_notice(quiet))
    task = f"{scen.name}/{algorithm}"
    total = round(scen.duration_s)
    done = 0
    with Progress(_sim_seconds, quiet=quiet) as progress:
        progress(task, 0, total)

        def tick(_t: float) -> None:
            nonlocal done
            done += 1
            progress(task, done, total)

        result = simulate(scen, algorithm=algorithm, seed=seed, progress=tick)
    summary = result.summary()
    if out_dir is not None:
        result.save(out_dir / f"{stem}.npz")
        (out_dir / f"{stem}.json").write_text(json.dumps(summary, indent=2) + "\n")
    if html is not None:
        from tubeavoid.cli_view import write_run_html

        write_run_html(result, html, scen)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(_human_summary(summary))


def _human_summary(s: dict[str, Any]) -> str:
    lines = [
        f"{s['scenario']} / {s['algorithm']}: {s['outcome']}"
        + (f" at {s['collision_time_s']} s" if s["collided"] else "")
        + (f" at {s['goal_time_s']} s" if s["goal_time_s"] is not None else ""),
        f"  min separation {s['min_separation_m']} m (body radius {s['body_radius_m']} m, "
        f"safety margin {s['safety_margin_m']} m), max tilt {s['max_tilt_deg']} deg, "
        f"path {s['path_length_m']} m, {s['sim_time_s']} s simulated in {s['wall_time_s']} s",
    ]
    for o in s["obstacles"]:
        lines.append(
            f"  obstacle {o['index']}: r = {o['radius_m']} m, first seen "
            f"{o['first_detected_s']} s, min separation {o['min_separation_m']} m "
            f"at {o['min_separation_time_s']} s"
        )
    return "\n".join(lines)


@cli.command()
def scenarios() -> None:
    """List the packaged scenarios."""
    from tubeavoid.scenario import load_scenario, packaged_scenarios

    for name in packaged_scenarios():
        click.echo(f"{name}\t{load_scenario(name).description}")


def _reproduce(out: str, duration: float | None, quiet: bool) -> None:
    from tubeavoid.reproduce import run_reproduction, validate_duration

    if duration is not None:
        try:
            validate_duration(duration)
        except ValueError as exc:
            raise UserError(f"--duration: {exc}") from None
    out_dir = make_out_dir(out)
    from tubeavoid.reproduce.specs import RUN_SPECS
    from tubeavoid.warmup import prepare_kernels

    prepare_kernels(tuple(dict.fromkeys(alg for _, _, alg in RUN_SPECS)),
                    notice=first_run_notice(quiet))
    with Progress(_reproduction_unit, quiet=quiet) as progress:
        report = run_reproduction(out_dir, duration_s=duration, log=click.echo,
                                  progress=progress)
    click.echo(
        f"wrote {len(report.figures)} figures and {report.table_path} to {out_dir}/"
    )


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="tubeavoid-out",
              show_default=True, help="Output folder.")
@click.option("--duration", type=float, default=None,
              help="Shorten the scenarios' simulated duration, s (for a quick look; from "
              "0.5 s up to the scenarios' own 20 s).")
@QUIET
def reproduce(out: str, duration: float | None, quiet: bool) -> None:
    """Reproduce the paper's Simulations I and II: runs, figures, REPRODUCTION.md."""
    _reproduce(out, duration, quiet)


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="tubeavoid-out",
              show_default=True, help="Output folder.")
@QUIET
def demo(out: str, quiet: bool) -> None:
    """The main job: `tubeavoid reproduce` into ./tubeavoid-out/."""
    _reproduce(out, None, quiet)


def _register_campaign_commands() -> None:
    # cli_campaign imports only click, so `tubeavoid --help` stays fast
    from tubeavoid.cli_campaign import campaign, sweep

    cli.add_command(campaign)
    cli.add_command(sweep)
    from tubeavoid.cli_view import view

    cli.add_command(view)


_register_campaign_commands()


def _click_wrapped(stream: object) -> bool:
    """Whether click has wrapped ``stream`` after a broken pipe (its
    ``PacifyFlushWrapper``, ``_PacifyFlushWrapper`` since Click 8.2, where the
    public name is a deprecated alias: recognised by name)."""
    return type(stream).__name__.lstrip("_") == "PacifyFlushWrapper"


def _reader_went_away() -> int:
    """The reader closed our stdout early (``tubeavoid scenarios | head -1``):
    not an error by shell convention. Point stdout at /dev/null so that the
    interpreter's final flush stays quiet, and exit 0."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.__stdout__.fileno())
    os.close(devnull)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``tubeavoid`` command; returns the exit code."""
    stdout_wrapped_before = _click_wrapped(sys.stdout)
    try:
        cli.main(args=argv, prog_name="tubeavoid", standalone_mode=False)
        # Flush here, not at interpreter exit, so that a reader that stopped
        # early (``tubeavoid scenarios | head -1``) is handled below.
        sys.stdout.flush()
    except click.exceptions.Abort:
        click.echo("tubeavoid: aborted", err=True)
        return 130
    except click.UsageError as exc:
        hint = f" (try '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        click.echo(f"tubeavoid: error: {exc.format_message()}{hint}", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"tubeavoid: error: {exc.format_message()}", err=True)
        return exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except BrokenPipeError:
        return _reader_went_away()
    except SystemExit:
        # click's own handling of EPIPE: it wraps stdout (in this call) and exits with 1.
        if not stdout_wrapped_before and _click_wrapped(sys.stdout):
            return _reader_went_away()
        raise
    except Exception as exc:  # noqa: BLE001 - the one place that maps crashes
        if os.environ.get("TUBEAVOID_DEBUG"):
            raise
        click.echo(f"tubeavoid: internal error: {type(exc).__name__}: {exc}", err=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
