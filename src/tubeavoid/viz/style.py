"""What every figure shares: resolution, colours, a pyplot-free figure, saving, coordinates.

matplotlib is imported inside the functions (:func:`mpl`) so that importing
:mod:`tubeavoid` stays light; figures use the object-oriented API
(``matplotlib.figure.Figure``, Agg canvas; no pyplot state, no window).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from tubeavoid.viz.series import EventMark

DPI = 120
"""Resolution of the PNGs, dots per inch."""

RUN_COLORS = ("#1f5fb4", "#e8771b", "#555555")
"""Line colours of the runs drawn together (bounding tube first, baseline second)."""

OBSTACLE_COLORS = ("#2a9d3a", "#c7282d", "#8a4fbf", "#8c564b", "#17becf")
"""Colours of obstacles 1, 2, 3, ..."""

MARK_COLOR = "#111111"


def mpl():
    """Import matplotlib with a non-interactive backend (only if pyplot is not in use)."""
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    return matplotlib


def new_figure(figsize: tuple[float, float], margins: dict[str, float] | None = None) -> Any:
    """A :class:`matplotlib.figure.Figure` not attached to pyplot.

    With ``margins`` (``subplots_adjust`` keywords, figure fractions) the
    layout is fixed, which renders about twice as fast as the default
    constrained layout; the time-series figures use it.
    """
    mpl()
    from matplotlib.figure import Figure

    if margins is None:
        return Figure(figsize=figsize, dpi=DPI, layout="constrained")
    fig = Figure(figsize=figsize, dpi=DPI)
    fig.subplots_adjust(**margins)
    return fig


def right_legend_margins(width_in: float, legend_in: float, **kw: float) -> dict[str, float]:
    """Margins leaving ``legend_in`` inches on the right for a legend."""
    out = dict(left=0.85 / width_in, right=1.0 - (legend_in + 0.15) / width_in, top=0.93,
               bottom=0.08, hspace=0.12)
    out.update(kw)
    return out


def save(fig: Any, path: str | Path) -> Path:
    """Write ``fig`` as a PNG at :data:`DPI` and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def obstacle_color(j: int) -> str:
    return OBSTACLE_COLORS[j % len(OBSTACLE_COLORS)]


def sphere_mesh(centre: np.ndarray, radius: float, n: int = 18) -> tuple[np.ndarray, ...]:
    """Mesh of a sphere in plot coordinates (x north, y east, altitude -z)."""
    u = np.linspace(0.0, 2.0 * np.pi, n)
    w = np.linspace(0.0, np.pi, n // 2 + 1)
    x = centre[0] + radius * np.outer(np.cos(u), np.sin(w))
    y = centre[1] + radius * np.outer(np.sin(u), np.sin(w))
    h = -centre[2] + radius * np.outer(np.ones_like(u), np.cos(w))
    return x, y, h


def mark_label(m: EventMark) -> str:
    paper = f", paper {m.paper_time_s:.2f} s" if m.paper_time_s is not None else ""
    return f"{m.letter}: {m.label} ({m.time_s:.2f} s{paper})"


def limits(points: np.ndarray, pad: float) -> np.ndarray:
    lo = np.nanmin(points, axis=0) - pad
    hi = np.nanmax(points, axis=0) + pad
    return np.stack([lo, hi])


def _clip(path: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """NaN the points of ``path`` (K, 3) outside the box ``lim`` (2, 3)."""
    out = path.astype(float).copy()
    outside = np.any((out < lim[0]) | (out > lim[1]), axis=1)
    out[outside] = np.nan
    return out


def plot_coords(p: np.ndarray) -> np.ndarray:
    """NED (..., 3) -> plot coordinates (north, east, altitude)."""
    q = np.array(p, dtype=float, copy=True)
    q[..., 2] = -q[..., 2]
    return q
