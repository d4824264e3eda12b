"""The campaign folder: its manifest and encounter files."""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tubeavoid.campaign.config import CampaignConfig, CampaignError
from tubeavoid.campaign.encounter import Encounter
from tubeavoid.campaign.results import format_value

MANIFEST_FORMAT = "tubeavoid-campaign/1"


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
            [enc.id, enc.encounter_class, format_value(enc.clear), len(obs),
             format_value(enc.goal_distance_m), format_value(enc.designed_min_separation_m),
             format_value(min(o.warning_s for o in obs)),
             format_value(min(o.crossing_time_s for o in obs)),
             " ".join(o.kind for o in obs),
             format_value(any(o.maneuvering for o in obs)), enc.sim_seed,
             f"encounters/{enc.id}.toml"]
        )
    (out / "encounters.csv").write_text(buf.getvalue(), encoding="utf-8")


