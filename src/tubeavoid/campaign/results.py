"""``results.csv``: its columns, and reading and appending rows."""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tubeavoid.campaign.config import CampaignError

# name -> type; order is the CSV column order
METRIC_FIELDS: dict[str, type] = {
    "outcome": str,
    "collided": bool,
    "collision_time_s": float,
    "goal_time_s": float,
    "min_separation_m": float,
    "max_tilt_deg": float,
    "path_length_m": float,
    "sim_time_s": float,
    "decisions": int,
    "avoid_decisions": int,
    "first_avoid_s": float,
    "last_avoid_s": float,
    "fallbacks": int,
}
"""Metrics a trial returns (missing ones are left empty)."""
ROW_FIELDS: dict[str, type] = {
    "encounter_id": str,
    "encounter_class": str,
    "designed_clear": bool,
    "algorithm": str,
    "seed": int,
    "n_obstacles": int,
    "goal_distance_m": float,
    "designed_min_separation_m": float,
    **METRIC_FIELDS,
    "error": str,
    "wall_time_s": float,
}
"""Columns of ``results.csv``, with their types."""
WALL_TIME_FIELDS = ("wall_time_s",)
"""Columns that differ between otherwise identical runs."""


def format_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    return str(value)


REQUIRED_FIELDS = ("encounter_id", "algorithm", "outcome")
"""Columns that are never empty in a row written by the runner."""


def parse_value(text: str, kind: type) -> Any:
    """A CSV cell as ``kind``; ``""`` is None (or ``""`` for text).

    Raises
    ------
    ValueError
        The text is not a value of that kind (the runner writes ``true``/``false``
        for booleans and only finite numbers).
    """
    if text == "":
        return "" if kind is str else None
    if kind is bool:
        if text not in ("true", "false"):
            raise ValueError(f"expected true or false, got {text!r}")
        return text == "true"
    if kind is int:
        return int(text)
    if kind is float:
        value = float(text)
        if not math.isfinite(value):
            raise ValueError(f"expected a finite number, got {text!r}")
        return value
    return text


def format_row(row: dict[str, Any]) -> str:
    """One CSV line (with newline) of :data:`ROW_FIELDS`."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([format_value(row.get(k)) for k in ROW_FIELDS])
    return buf.getvalue()


def read_results(path: str | Path, repair: bool = False) -> list[dict[str, Any]]:
    """Rows of a ``results.csv``, typed; a torn last line is ignored.

    Parameters
    ----------
    path : path-like
        The file (missing: no rows).
    repair : bool
        Also cut the torn last line off the file, so that appends start on a
        fresh line.

    Raises
    ------
    CampaignError
        The header is not :data:`ROW_FIELDS`, or a complete line is not a
        row (wrong number of cells, a cell that is not of its column's type,
        an empty key): the message names the file and the line.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    cut = data.rfind(b"\n") + 1
    if cut < len(data) and repair:
        with path.open("r+b") as fh:
            fh.truncate(cut)
    try:
        text = data[:cut].decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise CampaignError(f"{path}, line {line}: not UTF-8 text; {_FIX}") from None
    lines = text.split("\n")[:-1]
    if not lines:
        return []
    if next(csv.reader(lines[:1])) != list(ROW_FIELDS):
        raise CampaignError(f"{path}: unexpected columns; not a results file of this version")
    rows = []
    for number, values in enumerate(csv.reader(lines[1:]), start=2):
        if len(values) != len(ROW_FIELDS):
            raise CampaignError(f"{path}, line {number}: {len(values)} cells, expected "
                                f"{len(ROW_FIELDS)}; {_FIX}")
        row = {}
        for (k, t), v in zip(ROW_FIELDS.items(), values, strict=True):
            try:
                row[k] = parse_value(v, t)
            except ValueError as exc:
                raise CampaignError(f"{path}, line {number}, column {k}: {exc}; {_FIX}") from None
        empty = [k for k in REQUIRED_FIELDS if not row[k]]
        if empty:
            raise CampaignError(f"{path}, line {number}: empty {', '.join(empty)}; {_FIX}")
        rows.append(row)
    return rows


_FIX = "fix or delete that line, then rerun to resume"


def rewrite_results(path: str | Path, rows: Iterable[dict[str, Any]]) -> None:
    """Replace ``results.csv`` by ``rows`` atomically (a kill leaves the old file or the new)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(ROW_FIELDS) + "\n")
        for row in rows:
            fh.write(format_row(row))
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def rows_by_key(rows: Iterable[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Rows keyed by (encounter id, algorithm); the first row of a key wins."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:
        out.setdefault((r["encounter_id"], r["algorithm"]), r)
    return out


class ResultsWriter:
    """Appends rows to ``results.csv``, one flushed line each."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", encoding="utf-8", newline="")
        if new:
            self._fh.write(",".join(ROW_FIELDS) + "\n")
            self._fh.flush()

    def write(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to the OS, so a killed run loses nothing written."""
        self._fh.write(format_row(row))
        self._fh.flush()

    def close(self) -> None:
        """Flush and close."""
        self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()



def comparable(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows sorted by key with the wall-time columns removed (for equality tests)."""
    out = [{k: v for k, v in r.items() if k not in WALL_TIME_FIELDS} for r in rows]
    return sorted(out, key=lambda r: (r["encounter_id"], r["algorithm"]))


