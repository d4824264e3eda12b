"""Click commands ``campaign`` and ``sweep`` (registered by :mod:`tubeavoid.cli`).

Heavy modules (numpy, the simulator, matplotlib, dask) are imported inside
the command functions. User errors raise :class:`~tubeavoid.cli_common.UserError`
(exit code 2, one line on stderr) or ``click.BadParameter``; a campaign whose
runs errored ends with exit code 3 after writing its report.
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from tubeavoid.cli_common import (
    EXIT_RUNS_FAILED,
    Progress,
    UserError,
    algorithm_names,
    check_out,
)

CLASS_NAMES = ("head_on", "crossing", "overtaking", "vertical", "multi_threat", "maneuvering")
"""Encounter classes (``tubeavoid.campaign.config.CLASSES``; copied so that ``--help`` stays
light; a unit test checks that they agree)."""
EXTRA_CLASS_NAMES = ("urban",)
"""Classes drawn only when named in ``--classes`` (``tubeavoid.campaign.config.EXTRA_CLASSES``)."""

SWEEP_FAULTS: dict[str, tuple[str, str, str]] = {
    "range-noise": ("faults", "range_noise_std_m", "m"),
    "point-dropout": ("faults", "point_dropout_prob", ""),
    "scan-dropout": ("faults", "scan_dropout_prob", ""),
    "latency": ("faults", "latency_s", "s"),
    "clutter": ("faults", "clutter_points", "points per scan"),
    "maneuvering-fraction": ("generator", "maneuvering_fraction", ""),
}
"""Sweepable fault name -> (config group, field, unit)."""


FAULT_OPTIONS: dict[str, str] = {
    "range_noise_std_m": "--range-noise",
    "point_dropout_prob": "--point-dropout",
    "scan_dropout_prob": "--scan-dropout",
    "latency_s": "--latency",
    "clutter_points": "--clutter",
}
"""FaultConfig field -> its option."""


class RunsFailed(click.ClickException):
    """The campaign finished, but some runs errored: exit code 3."""

    exit_code = EXIT_RUNS_FAILED

    def show(self, file: Any = None) -> None:  # noqa: D102 - click API
        click.echo(f"tubeavoid: error: {self.format_message()}", err=True)


class _AlgorithmsOption(click.Option):
    """``--algorithms``, whose help lists the algorithms when it is shown."""

    def get_help_record(self, ctx: click.Context) -> tuple[str, str] | None:  # noqa: D102
        self.help = f"Comma-separated: {', '.join(algorithm_names())}."
        return super().get_help_record(ctx)


# ------------------------------------------------------------ option parsing
def _scenario_key(group: str, name: str) -> str:
    """The scenario key a swept field sets (``sensor.dropout_prob`` for the
    campaign's ``point_dropout_prob``), or ``group.name`` for generator fields."""
    from tubeavoid.campaign.config import FAULT_SCENARIO_KEYS

    if group == "faults":
        return FAULT_SCENARIO_KEYS.get(name, f"{group}.{name}")
    return f"{group}.{name}"


def _algorithms(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in value.split(",") if v.strip())
    known = algorithm_names()
    bad = [n for n in names if n not in known]
    if not names or bad:
        raise click.BadParameter(
            f"{', '.join(bad) or 'nothing given'}: choose from {', '.join(known)}"
        )
    if len(set(names)) != len(names):
        raise click.BadParameter("each algorithm may be given once")
    return names


def _classes(ctx: click.Context, param: click.Parameter, value: str | None):
    if value is None:
        return None
    names = tuple(v.strip() for v in value.split(",") if v.strip())
    known = CLASS_NAMES + EXTRA_CLASS_NAMES
    bad = [n for n in names if n not in known]
    if not names or bad or len(set(names)) != len(names):
        raise click.BadParameter(f"give distinct names among {', '.join(known)}")
    return names


def _pair(ctx: click.Context, param: click.Parameter, value: str | None):
    if value is None:
        return None
    parts = value.split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise click.BadParameter(f"expected LOW,HIGH (two numbers), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise click.BadParameter(f"need finite LOW <= HIGH, got {value!r}")
    return (lo, hi)


def _levels(ctx: click.Context, param: click.Parameter, value: str) -> tuple[float, ...]:
    try:
        levels = tuple(float(v) for v in value.split(",") if v.strip())
    except ValueError:
        raise click.BadParameter(f"expected numbers separated by commas, got {value!r}") from None
    if not levels or any(not math.isfinite(v) or v < 0 for v in levels):
        raise click.BadParameter("need one or more finite levels >= 0")
    if len(set(levels)) != len(levels):
        raise click.BadParameter("levels must be distinct")
    return levels


def _fault(field: str) -> Callable[[click.Context, click.Parameter, Any], Any]:
    """Callback checking one fault option against the bounds of its parameter (params.py)."""

    def check(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        from tubeavoid.campaign.config import FaultConfig

        try:
            FaultConfig(**{field: value})
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
        return value

    return check


def _trial(ctx: click.Context, param: click.Parameter, value: str | None):
    if value is None:
        return None
    module, _, name = value.partition(":")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError):
        raise click.BadParameter(f"cannot import {value!r} (MODULE:FUNCTION)") from None
    if not callable(fn):
        raise click.BadParameter(f"{value!r} is not callable")
    return fn


def _common_options(func: Callable) -> Callable:
    """Options shared by ``campaign`` and ``sweep``."""
    options = [
        click.option("--n", "n", type=click.IntRange(min=1), default=100, show_default=True,
                     help="Number of encounters."),
        click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
                     help="Campaign seed: the same seed gives the same encounters."),
        click.option("--algorithms", default="tube-safe,tube,cone,none", show_default=True,
                     callback=_algorithms, cls=_AlgorithmsOption),
        click.option("--workers", type=click.IntRange(min=1), default=None,
                     help="Local worker processes [default: the core count]."),
        click.option("--scheduler", metavar="ADDRESS", default=None,
                     help="Dask distributed scheduler (e.g. tcp://host:8786) instead of "
                     "local processes; needs the 'parallel' extra."),
        click.option("--classes", default=None, callback=_classes,
                     help="Encounter classes drawn from [default: "
                     + ", ".join(CLASS_NAMES) + "; also: " + ", ".join(EXTRA_CLASS_NAMES)
                     + " (poles, walls and buildings on the ground, plus moving spheres)]."),
        click.option("--speed", default=None, callback=_pair, metavar="LOW,HIGH",
                     help="Obstacle speed at the crossing, m/s [default: 1,6]."),
        click.option("--radius", default=None, callback=_pair, metavar="LOW,HIGH",
                     help="Obstacle radius, m [default: 1,3]."),
        click.option("--crossing-time", default=None, callback=_pair, metavar="LOW,HIGH",
                     help="Planned crossing time, s [default: 3,11]."),
        click.option("--obstacles", default=None, callback=_pair, metavar="LOW,HIGH",
                     help="Obstacles of a multi-threat encounter [default: 2,8]."),
        click.option("--goal-distance", default=None, callback=_pair, metavar="LOW,HIGH",
                     help="Goal distance along +x, m [default: 30,40]."),
        click.option("--ground-z", default=None, callback=_pair, metavar="LOW,HIGH",
                     help="A flat ground LOW to HIGH m below the start in every encounter "
                     "(drawn per encounter; the encounters are otherwise the same) "
                     "[default: none; urban encounters: 3,8]."),
        click.option("--duration", type=float, default=None,
                     help="Simulated time limit per encounter, s [default: 25]."),
        click.option("--min-warning", type=float, default=None,
                     help="Least time from entering sensor range to the crossing, s "
                     "[default: 2.5]."),
        click.option("--clear-fraction", type=click.FloatRange(0, 1), default=None,
                     help="Fraction of clear near-miss encounters [default: 0.1]."),
        click.option("--maneuvering-fraction", type=click.FloatRange(0, 1), default=None,
                     help="Probability that an obstacle of another class maneuvers too "
                     "[default: 0]."),
        click.option("--range-noise", type=click.FloatRange(min=0), default=0.0,
                     show_default=True,
                     callback=_fault("range_noise_std_m"),
                     help="LiDAR range noise standard deviation, m."),
        click.option("--point-dropout", type=click.FloatRange(0, 1, max_open=True),
                     default=0.0, show_default=True,
                     callback=_fault("point_dropout_prob"),
                     help="Probability a LiDAR point is lost."),
        click.option("--scan-dropout", type=click.FloatRange(0, 1, max_open=True),
                     default=0.0, show_default=True,
                     callback=_fault("scan_dropout_prob"),
                     help="Probability a whole scan is lost."),
        click.option("--latency", type=click.FloatRange(min=0), default=0.0, show_default=True,
                     callback=_fault("latency_s"),
                     help="Scan latency, s."),
        click.option("--clutter", type=click.IntRange(min=0), default=0, show_default=True,
                     callback=_fault("clutter_points"),
                     help="Spurious LiDAR points per scan."),
        click.option("--quiet", "-q", is_flag=True,
                     help="No progress on stderr (bars on a terminal, else a line every few "
                     "seconds)."),
        click.option("--trial", default=None, callback=_trial, hidden=True,
                     help="MODULE:FUNCTION trial(encounter, algorithm, seed) -> metrics, "
                     "instead of the simulator (for tests and custom studies)."),
    ]
    for opt in reversed(options):
        func = opt(func)
    return func


CONFIG_OPTIONS: dict[str, str] = {
    "n": "--n",
    "seed": "--seed",
    "classes": "--classes",
    "speed_mps": "--speed",
    "radius_m": "--radius",
    "crossing_time_s": "--crossing-time",
    "n_obstacles": "--obstacles",
    "goal_distance_m": "--goal-distance",
    "ground_z_m": "--ground-z",
    "duration_s": "--duration",
    "min_warning_s": "--min-warning",
    "clear_fraction": "--clear-fraction",
    "maneuvering_fraction": "--maneuvering-fraction",
    **FAULT_OPTIONS,
}
"""Configuration field -> its option, to name the flag in an error."""


def _flag_error(exc: ValueError) -> str:
    """The message of a configuration error, led by the option it comes from."""
    text = str(exc)
    field = text.split(":", 1)[0].strip()
    flag = CONFIG_OPTIONS.get(field)
    return f"{flag}: {text}" if flag else text


def _config(kw: dict[str, Any]):
    """CampaignConfig from the parsed options."""
    from tubeavoid.campaign.config import CampaignConfig, FaultConfig, GeneratorConfig

    gen_opts = {
        "classes": kw["classes"],
        "speed_mps": kw["speed"],
        "radius_m": kw["radius"],
        "crossing_time_s": kw["crossing_time"],
        "n_obstacles": kw["obstacles"],
        "goal_distance_m": kw["goal_distance"],
        "duration_s": kw["duration"],
        "min_warning_s": kw["min_warning"],
        "clear_fraction": kw["clear_fraction"],
        "maneuvering_fraction": kw["maneuvering_fraction"],
        "ground_z_m": kw["ground_z"],
    }
    try:
        generator = GeneratorConfig(**{k: v for k, v in gen_opts.items() if v is not None})
        faults = FaultConfig(
            range_noise_std_m=kw["range_noise"],
            point_dropout_prob=kw["point_dropout"],
            scan_dropout_prob=kw["scan_dropout"],
            latency_s=kw["latency"],
            clutter_points=kw["clutter"],
        )
        return CampaignConfig(
            n=kw["n"], seed=kw["seed"], algorithms=kw["algorithms"],
            generator=generator, faults=faults,
        )
    except ValueError as exc:
        raise UserError(_flag_error(exc)) from None


def _run_one(config, out: Path, kw: dict[str, Any], label: str) -> dict[str, Any]:
    """Run or resume one campaign with progress on stderr; write its report; return the summary."""
    from tubeavoid.campaign.config import CampaignError
    from tubeavoid.campaign.generator import GenerationError
    from tubeavoid.campaign.runner import run_campaign

    if kw["scheduler"] is None and kw["trial"] is None:
        # On a fresh install, compile the kernels once here, on two cores,
        # before the workers start (each would compile all of them itself).
        from tubeavoid.cli_common import first_run_notice
        from tubeavoid.warmup import prepare_kernels

        gen = config.generator
        prepare_kernels(config.algorithms,
                        scenes="urban" in gen.classes or gen.ground_z_m is not None,
                        notice=first_run_notice(kw["quiet"]), only_if_fresh=True)
    with Progress("runs", quiet=kw["quiet"]) as progress:
        try:
            run = run_campaign(
                config, out, workers=kw["workers"], scheduler=kw["scheduler"], trial=kw["trial"],
                progress=lambda done, total: progress(label, done, total),
            )
        except (CampaignError, GenerationError) as exc:
            raise UserError(str(exc)) from None
        except KeyboardInterrupt:
            progress.close()
            click.echo(f"interrupted; rows so far are in {out / 'results.csv'}: rerun the same "
                       "command to resume", err=True)
            raise
    if run.resumed and run.ran:
        click.echo(f"resumed {out}: {run.resumed} rows were there, {run.ran} run now", err=True)
    from tubeavoid.campaign.report import finalize  # scipy and matplotlib: only at the end

    # real simulations only: a custom --trial has no run to replay
    return finalize(out, config, run.rows, replays=kw["trial"] is None)


def _table(summary: dict[str, Any], algorithms: tuple[str, ...]) -> str:
    def ci(s: dict, key: str) -> str:
        v, c = s.get(key), s.get(f"{key}_ci95")
        return "-" if v is None else f"{v:.3f} [{c[0]:.3f}, {c[1]:.3f}]"

    lines = [f"{'algorithm':<9} {'n':>5}  {'collision rate [95% CI]':<25} "
             f"{'sep < margin':<25} {'goal reached':<25} {'nuisance':<25} errors"]
    for a in algorithms:
        s = summary[a]
        lines.append(
            f"{a:<9} {s['n']:>5}  {ci(s, 'collision_rate'):<25} "
            f"{ci(s, 'margin_violation_rate'):<25} {ci(s, 'goal_reached_rate'):<25} "
            f"{ci(s, 'nuisance_rate'):<25} {s['errors']}"
        )
    return "\n".join(lines)


def _failed(summary: dict[str, Any]) -> int:
    """Rows of failed runs in a campaign's summary (the reference rows included)."""
    return sum(summary["campaign"]["error_rows"].values())


def _failure_message(failed: int, where: str) -> str:
    return (f"{failed} runs failed (their rows in {where} have outcome 'error' and the "
            "message in the 'error' column); rerun the same command to retry them")


# ------------------------------------------------------------------ commands
@click.command("campaign")
@_common_options
@click.option("--out", type=click.Path(file_okay=False), default="campaign-out",
              show_default=True, help="Campaign folder (rerun with the same arguments to resume).")
def campaign(**kw: Any) -> None:
    """Fly N random encounters with each algorithm; write statistics and a report.

    Writes OUT/encounters/*.toml (each rerunnable with `tubeavoid run FILE`),
    OUT/results.csv (one row per encounter and algorithm, appended as runs
    finish, plus an obstacle-free 'straight' reference row per encounter),
    OUT/summary.json, OUT/report.md and PNG figures. An interrupted campaign
    resumes where it stopped when started again with the same arguments
    (failed runs are run again); the same arguments with a larger --n fly
    only the new encounters. One campaign at a time may use a folder.

    Exit codes: 0 every run done; 2 a user error (bad option, unwritable or
    busy --out, a folder of another campaign, a malformed results.csv line,
    an unreachable scheduler, a lost worker); 3 the campaign finished but
    some runs failed (counted per algorithm in the table and summary.json).
    """
    config = _config(kw)
    out = check_out(kw["out"])
    summary = _run_one(config, out, kw, "campaign")
    click.echo(_table(summary, config.algorithms))
    click.echo(f"wrote {out / 'results.csv'}, {out / 'summary.json'}, {out / 'report.md'}")
    failed = _failed(summary)
    if failed:
        raise RunsFailed(_failure_message(failed, str(out / "results.csv")))


@click.command("sweep")
@click.option("--fault", required=True, type=click.Choice(list(SWEEP_FAULTS)),
              help="The fault (or robustness option) to vary.")
@click.option("--levels", required=True, callback=_levels, metavar="L1,L2,...",
              help="Values of the fault, e.g. 0,0.05,0.1.")
@_common_options
@click.option("--out", type=click.Path(file_okay=False), default="sweep-out",
              show_default=True, help="Sweep folder: one campaign subfolder per level.")
def sweep(**kw: Any) -> None:
    """Run one campaign per level of a fault; plot collision rate against the level.

    The other fault options stay as given for every level. Writes
    OUT/FAULT-LEVEL/ (a full campaign each, resumable), OUT/sweep.json and
    OUT/sweep_FAULT.png. Exit codes as for `campaign`: 3 when runs of any
    level failed.
    """
    from tubeavoid.campaign.config import config_replace

    fault = kw["fault"]
    group, name, unit = SWEEP_FAULTS[fault]
    levels = kw["levels"]
    if fault == "clutter" and any(v != int(v) for v in levels):
        raise click.BadParameter("clutter levels must be whole numbers", param_hint="--levels")
    if group == "faults" and name.endswith("_prob") and any(v >= 1 for v in levels):
        raise click.BadParameter("probabilities must be below 1", param_hint="--levels")
    if fault == "maneuvering-fraction" and any(v > 1 for v in levels):
        raise click.BadParameter("fractions must be at most 1", param_hint="--levels")
    base = _config(kw)
    out = check_out(kw["out"])
    results: dict[str, list[dict[str, Any]]] = {a: [] for a in base.algorithms}
    folders = []
    failed = 0
    for level in levels:
        value: float | int = int(level) if fault == "clutter" else float(level)
        try:
            config = config_replace(base, **{f"{group}__{name}": value})
        except ValueError as exc:
            raise UserError(str(exc)) from None
        sub = f"{fault}-{value:g}"
        folders.append(sub)
        summary = _run_one(config, out / sub, kw, f"{fault}={value:g}")
        failed += _failed(summary)
        for a in base.algorithms:
            s = summary[a]
            results[a].append({
                "level": value,
                "folder": sub,
                "n": s["n"],
                "errors": s["errors"],
                "collision_rate": s["collision_rate"],
                "collision_rate_ci95": s["collision_rate_ci95"],
                "margin_violation_rate": s["margin_violation_rate"],
                "margin_violation_rate_ci95": s["margin_violation_rate_ci95"],
                "goal_reached_rate": s["goal_reached_rate"],
                "nuisance_rate": s["nuisance_rate"],
                "min_separation_m_median": s["min_separation_m"]["median"],
            })
    doc = {
        "fault": fault,
        "parameter": _scenario_key(group, name),
        "unit": unit,
        "levels": [int(v) if fault == "clutter" else v for v in levels],
        "algorithms": list(base.algorithms),
        "n": base.n,
        "seed": base.seed,
        "folders": folders,
        "results": results,
    }
    (out / "sweep.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    from tubeavoid.viz.campaign_plots import plot_sweep

    png = plot_sweep(doc, out / f"sweep_{fault}.png")
    for a in base.algorithms:
        pts = ", ".join(f"{p['level']:g}: {p['collision_rate']:.3f}" for p in results[a])
        click.echo(f"{a:<5} collision rate by {fault}: {pts}")
    click.echo(f"wrote {out / 'sweep.json'} and {png}")
    if failed:
        raise RunsFailed(_failure_message(failed, f"{out}/*/results.csv"))
