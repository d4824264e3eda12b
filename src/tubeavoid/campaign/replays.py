"""3-D replays of a campaign's failed and closest encounters, for its report.

Runs are not kept by a campaign (only their metrics rows), so each selected
(encounter, algorithm) is flown again from its scenario file with the row's
seed, which reproduces it exactly, and written as a self-contained HTML replay
(:func:`tubeavoid.viz.replay.write_replay`; needs plotly, the ``view`` extra).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tubeavoid.campaign.config import REFERENCE

__all__ = ["ReplayLink", "select_replays", "write_campaign_replays"]


@dataclass(frozen=True)
class ReplayLink:
    """One replay written for the report.

    Attributes
    ----------
    algorithm, encounter_id : str
        The run.
    reason : str
        "collision" or "closest approach".
    min_separation_m : float
        The row's minimum separation, m.
    href : str
        Path of the HTML file relative to the campaign folder.
    """

    algorithm: str
    encounter_id: str
    reason: str
    min_separation_m: float
    href: str


def select_replays(
    rows: Sequence[dict[str, Any]], algorithms: Sequence[str], max_failures: int = 3
) -> list[tuple[dict[str, Any], str]]:
    """Rows to replay: per avoiding algorithm, up to ``max_failures`` collisions
    (closest first) and the closest approach that did not collide."""
    picks: list[tuple[dict[str, Any], str]] = []
    for alg in algorithms:
        if alg in ("none", REFERENCE):
            continue
        own = [r for r in rows if r["algorithm"] == alg and r["outcome"] != "error"
               and r["min_separation_m"] is not None]  # fmt: skip
        own.sort(key=lambda r: (r["min_separation_m"], r["encounter_id"]))
        failed = [r for r in own if r["outcome"] == "collision"][:max_failures]
        picks += [(r, "collision") for r in failed]
        safe = [r for r in own if r["outcome"] != "collision"]
        if safe:
            picks.append((safe[0], "closest approach"))
    return picks


def write_campaign_replays(
    out_dir: str | Path,
    rows: Sequence[dict[str, Any]],
    algorithms: Sequence[str],
    max_failures: int = 3,
    log: Callable[[str], None] = lambda _m: None,
) -> list[ReplayLink]:
    """Fly the selected rows again and write their replays to ``out_dir/replays``.

    Returns an empty list (and says why through ``log``) when plotly is not
    installed or an encounter file is missing.
    """
    try:
        import plotly  # noqa: F401
    except ImportError:
        log("replays skipped: plotly is not installed (pip install 'tubeavoid[view]')")
        return []
    from tubeavoid.scenario import load_scenario
    from tubeavoid.sim import simulate
    from tubeavoid.viz.replay import write_replay

    out = Path(out_dir)
    links: list[ReplayLink] = []
    for row, reason in select_replays(rows, algorithms, max_failures):
        enc, alg = row["encounter_id"], row["algorithm"]
        path = out / "encounters" / f"{enc}.toml"
        if not path.is_file():
            log(f"replay of {enc}/{alg} skipped: {path} is missing")
            continue
        scen = load_scenario(str(path))
        result = simulate(scen, alg, seed=int(row["seed"]))
        (out / "replays").mkdir(exist_ok=True)
        href = f"replays/{enc}-{alg}.html"
        write_replay(result, out / href, lidar=scen.params.sensor,
                     title=f"{enc} / {alg} ({reason})")
        links.append(ReplayLink(alg, enc, reason, float(row["min_separation_m"]), href))
    return links
