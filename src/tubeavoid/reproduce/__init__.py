"""Reproduce the paper's Simulations I and II: runs, figures and an event-by-event table.

:func:`run_reproduction` flies Simulation I with the bounding tube and with the
collision-cone baseline and Simulation II with the bounding tube, saves each
run (``.npz`` and ``.json``), draws the counterparts of the paper's Figs. 7-24,
and writes ``REPRODUCTION.md``: for every event the paper reports
(:mod:`tubeavoid.paper`) the paper's value, ours, the difference, and for
each difference above 0.3 s or 0.3 m a sentence built from what the run shows
(facts are stated as facts; causes that cannot be read off the run are
labelled "Hypothesis"). Nothing in the table is typed in: every "ours"
number and every number in an explanation comes from the runs.

:func:`write_docs` copies the table and a few key figures into ``docs/``.
"""


from tubeavoid.reproduce.compare import (
    ComparisonRow,
    aiming_point_rows,
    compare_run,
    source_window_rows,
)
from tubeavoid.reproduce.run import MIN_DURATION_S, run_reproduction, validate_duration, write_docs
from tubeavoid.reproduce.specs import (
    DISTANCE_TOLERANCE_M,
    DOC_FIGURES,
    RUN_SPECS,
    TIME_TOLERANCE_S,
    FigureInfo,
    ReproductionReport,
)

__all__ = [
    "RUN_SPECS",
    "TIME_TOLERANCE_S",
    "DISTANCE_TOLERANCE_M",
    "DOC_FIGURES",
    "ComparisonRow",
    "FigureInfo",
    "ReproductionReport",
    "run_reproduction",
    "compare_run",
    "aiming_point_rows",
    "source_window_rows",
    "write_docs",
    "validate_duration",
    "MIN_DURATION_S",
]
