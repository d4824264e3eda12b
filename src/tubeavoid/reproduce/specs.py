"""What the reproduction consists of and what it returns: runs, tolerances, names, report."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tubeavoid.reproduce.compare import ComparisonRow
    from tubeavoid.sim import RunResult

ProgressFn = Callable[[str, int, int], None]
"""``progress(task, done, total)``: a run's task (its log label, e.g. ``"[1/3] sim1 tube"``)
counts simulated seconds, :data:`FIGURES_TASK` counts figures."""
FIGURES_TASK = "figures"
"""Task name of the figure-drawing step."""

RUN_SPECS: tuple[tuple[str, str, str], ...] = (
    ("sim1_tube", "sim1", "tube"),
    ("sim1_cone", "sim1", "cone"),
    ("sim2_tube", "sim2", "tube"),
)
"""(run name, packaged scenario, algorithm) of the reproduction, in run order."""

TIME_TOLERANCE_S = 0.3
"""Time differences above this get an explanation, s."""
DISTANCE_TOLERANCE_M = 0.3
"""Distance differences above this get an explanation, m."""

DOC_FIGURES = (
    "sim1_trajectory_3d.png",
    "sim1_separation.png",
    "sim1_tube_construction.png",
    "sim1_cone_candidates.png",
    "sim2_trajectory_views.png",
    "sim2_separation.png",
    "sim2_cluster_management.png",
)
"""Figures :func:`write_docs` copies into ``docs/figures``."""

RUNS_HERE = "the runs saved next to this file"
"""Phrase of the table's header that :func:`write_docs` rewrites."""

RUN_TITLES = {
    "sim1_tube": "Simulation I, bounding tube",
    "sim1_cone": "Simulation I, baseline (collision cone [24])",
    "sim2_tube": "Simulation II, bounding tube",
}
SHORT_NAMES = {
    "sim1_tube": "bounding tube",
    "sim1_cone": "baseline (cone)",
    "sim2_tube": "bounding tube",
}



@dataclass(frozen=True)
class FigureInfo:
    """A written figure: file, what it shows, the paper's counterpart."""

    path: Path
    description: str
    paper_figure: str


@dataclass
class ReproductionReport:
    """What :func:`run_reproduction` produced.

    Attributes
    ----------
    out_dir : Path
        Output folder.
    figures : list of Path
        PNG files written.
    figure_info : list of FigureInfo
        The same, with descriptions.
    table_path : Path
        ``REPRODUCTION.md``.
    events : list of ComparisonRow
        The event comparison, all runs.
    aiming : list of dict
        Aiming points at the first avoidance decision, paper vs ours.
    sources : list of dict
        Simulation II: which obstacle's tube the aiming point comes from.
    runs : dict
        Run name -> RunResult.
    run_files : dict
        Run name -> (npz path, json path).
    wall_time_s : float
        Total wall time, s.
    """

    out_dir: Path
    figures: list[Path]
    figure_info: list[FigureInfo]
    table_path: Path
    events: list[ComparisonRow]
    aiming: list[dict[str, Any]]
    sources: list[dict[str, Any]]
    runs: dict[str, RunResult]
    run_files: dict[str, tuple[Path, Path]] = field(default_factory=dict)
    wall_time_s: float = 0.0
