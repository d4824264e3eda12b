"""The campaign folder: its manifest and encounter files."""

from __future__ import annotations

import csv
import io
import json
import os
import socket
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tubeavoid.campaign.config import CampaignConfig, CampaignError
from tubeavoid.campaign.encounter import Encounter
from tubeavoid.campaign.results import format_value

MANIFEST_FORMAT = "tubeavoid-campaign/1"
RESULTS_CSV = "results.csv"
LOCK_FILE = "campaign.lock"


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

    A folder holding the same campaign with fewer encounters is extended: its
    manifest's ``n`` becomes ``config.n`` (encounter ``i`` does not depend on
    ``n``, so the rows already there stay valid). With ``write=False`` only
    the checks are made (nothing is created), so a campaign whose encounters
    cannot be generated leaves no manifest behind.

    Raises
    ------
    CampaignError
        The folder holds a campaign made with other arguments or with more
        encounters, or results without a manifest, or cannot be written.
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
        if (not isinstance(have, dict) or have.get("format") != MANIFEST_FORMAT
                or not isinstance(have.get("config"), dict)):
            raise CampaignError(f"{path}: not a tubeavoid campaign manifest")
        have_config = have["config"]
        diff = [k for k in _diff_keys(have_config, wanted["config"]) if k != "n"]
        if diff:
            raise CampaignError(
                f"{out} holds a campaign made with other arguments (differs in "
                f"{', '.join(diff)}); use another --out or the same arguments"
            )
        have_n = have_config.get("n")
        if not isinstance(have_n, int) or isinstance(have_n, bool):
            raise CampaignError(f"{path}: not a tubeavoid campaign manifest (n)")
        if have_n > config.n:
            raise CampaignError(
                f"{out} holds a campaign of {have_n} encounters; rerun with n (--n) of "
                f"{have_n} or more to resume or extend it, or use another --out"
            )
        if have_n < config.n and write:
            _write_manifest(path, wanted)
        return out
    if (out / RESULTS_CSV).exists():
        raise CampaignError(f"{out} has {RESULTS_CSV} but no campaign.json; refusing to mix runs")
    if not write:
        return out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f"cannot create {out}: {exc.strerror}") from None
    _write_manifest(path, wanted)
    return out


def _write_manifest(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    try:
        tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise CampaignError(f"cannot write {path}: {exc.strerror}") from None


class FolderLock:
    """An exclusive lock on a campaign folder, so that two campaigns never write one folder.

    The lock is ``fcntl.flock`` on ``campaign.lock``, which holds the owner's
    pid and host for the message. The operating system drops it when the
    owner exits, however it ends (a lock file left by a killed campaign is
    simply taken over).
    """

    def __init__(self, out_dir: str | Path) -> None:
        self.path = Path(out_dir) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        """Take the lock or raise :class:`CampaignError` naming its holder."""
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise CampaignError(f"cannot create {self.path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 200).decode("utf-8", errors="replace").strip() or "?"
            os.close(fd)
            raise CampaignError(
                f"{self.path.parent} is in use by another campaign ({holder}); wait for it to "
                "end or stop it, then rerun to resume"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Drop the lock (the file stays: removing it could let a third campaign in early)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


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


