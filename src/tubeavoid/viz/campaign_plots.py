"""Figures of a campaign report and of a fault sweep (PNG, matplotlib Agg).

matplotlib is imported inside the functions, and only its object-oriented
API with the Agg canvas is used, so no global backend state is touched.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

COLORS = {
    "tube": "tab:blue", "tube-safe": "tab:green", "cone": "tab:orange", "vo": "tab:purple",
    "orca": "tab:brown", "none": "tab:gray",
}
"""One colour per registered algorithm, the same in every campaign figure."""


def _figure(width: float = 7.0, height: float = 4.2):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_min_separation_cdf(
    min_sep: Mapping[str, Sequence[float]],
    path: str | Path,
    safety_margin_m: float,
    body_radius_m: float,
) -> Path:
    """Empirical CDF of the per-run minimum separation (m), one curve per algorithm.

    Parameters
    ----------
    min_sep : mapping
        Algorithm -> minimum separations (vehicle centre to obstacle surface), m.
    path : path-like
        PNG file written.
    safety_margin_m, body_radius_m : float
        Drawn as vertical reference lines, m.
    """
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    hi = 0.0
    for alg, values in min_sep.items():
        v = np.sort(np.asarray([x for x in values if x is not None], dtype=float))
        if v.size == 0:
            continue
        y = np.arange(1, v.size + 1) / v.size
        ax.step(np.concatenate([[v[0]], v]), np.concatenate([[0.0], y]), where="post",
                label=f"{alg} (n={v.size})", color=COLORS.get(alg))
        hi = max(hi, float(np.percentile(v, 98)))
    ax.axvline(body_radius_m, color="k", lw=0.8, ls=":", label=f"body radius {body_radius_m} m")
    ax.axvline(safety_margin_m, color="tab:red", lw=0.8, ls="--",
               label=f"safety margin {safety_margin_m} m")
    ax.set_xlim(left=min(0.0, ax.get_xlim()[0]), right=max(hi * 1.1, safety_margin_m * 2))
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("minimum separation, vehicle centre to obstacle surface (m)")
    ax.set_ylabel("fraction of runs")
    ax.set_title("Distribution of the minimum separation")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, Path(path))


def plot_collision_rates(summary: Mapping[str, Any], algorithms: Sequence[str],
                         path: str | Path) -> Path:
    """Collision rate with 95 % Wilson intervals, overall and per encounter class.

    Parameters
    ----------
    summary : mapping
        The campaign summary (``{algorithm: {"collision_rate": ..., "by_class": ...}}``).
    algorithms : sequence of str
        Algorithms to draw.
    path : path-like
        PNG file written.
    """
    groups = ["all"]
    for alg in algorithms:
        for cls in summary[alg].get("by_class", {}):
            if cls not in groups:
                groups.append(cls)
    fig = _figure(max(7.0, 1.2 * len(groups) + 2.0))
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(len(algorithms), 1)
    x = np.arange(len(groups))
    for i, alg in enumerate(algorithms):
        rates, lo, hi = [], [], []
        for g in groups:
            s = summary[alg] if g == "all" else summary[alg].get("by_class", {}).get(g)
            if not s or s.get("collision_rate") is None:
                rates.append(np.nan)
                lo.append(0.0)
                hi.append(0.0)
                continue
            r = s["collision_rate"]
            ci = s["collision_rate_ci95"]
            rates.append(r)
            lo.append(r - ci[0])
            hi.append(ci[1] - r)
        ax.bar(x + (i - (len(algorithms) - 1) / 2) * width, rates, width, label=alg,
               color=COLORS.get(alg), yerr=[lo, hi], capsize=3, error_kw={"lw": 0.8})
    ax.set_xticks(x, [g.replace("_", "\n") for g in groups])
    # headroom above 1 keeps the legend off the bars
    ax.set_ylim(0.0, 1.2)
    ax.set_yticks(np.linspace(0.0, 1.0, 6))
    ax.set_ylabel("collision rate (95% Wilson interval)")
    ax.set_title("Collision rate by encounter class")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", ncols=max(len(algorithms), 1))
    return _save(fig, Path(path))


def plot_overheads(
    time_overhead: Mapping[str, Sequence[float]],
    path_overhead: Mapping[str, Sequence[float]],
    path: str | Path,
) -> Path:
    """Box plots of the time (s) and path-length (m) overheads per algorithm."""
    fig = _figure(9.0, 4.0)
    for k, (data, label) in enumerate(
        ((time_overhead, "time overhead (s)"), (path_overhead, "path-length overhead (m)"))
    ):
        ax = fig.add_subplot(1, 2, k + 1)
        names = [a for a, v in data.items() if len(v)]
        if names:
            ax.boxplot([np.asarray(data[a], float) for a in names], showfliers=True,
                       flierprops={"markersize": 3})
            ax.set_xticks(np.arange(1, len(names) + 1), names)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Overhead against the obstacle-free straight flight (goal reached)")
    return _save(fig, Path(path))


def plot_sweep(sweep: Mapping[str, Any], path: str | Path) -> Path:
    """Collision rate (95 % Wilson interval) against the fault level, per algorithm.

    Parameters
    ----------
    sweep : mapping
        The ``sweep.json`` document: ``fault``, ``unit``, ``levels``,
        ``results[algorithm] = [{"level", "collision_rate", "collision_rate_ci95"}, ...]``.
    path : path-like
        PNG file written.
    """
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    levels = np.asarray(sweep["levels"], dtype=float)
    span = float(levels.max() - levels.min()) if levels.size > 1 else 1.0
    algs = list(sweep["results"])
    for i, alg in enumerate(algs):
        pts = sweep["results"][alg]
        x = np.array([p["level"] for p in pts], dtype=float)
        # small horizontal offsets keep overlapping error bars readable
        x = x + (i - (len(algs) - 1) / 2) * 0.01 * (span or 1.0)
        r = np.array([np.nan if p["collision_rate"] is None else p["collision_rate"] for p in pts])
        lo = np.array([0.0 if p["collision_rate_ci95"] is None else p["collision_rate_ci95"][0]
                       for p in pts])
        hi = np.array([0.0 if p["collision_rate_ci95"] is None else p["collision_rate_ci95"][1]
                       for p in pts])
        ax.errorbar(x, r, yerr=[np.nan_to_num(r - lo), np.nan_to_num(hi - r)], marker="o",
                    capsize=3, label=alg, color=COLORS.get(alg))
    unit = sweep.get("unit") or ""
    ax.set_xlabel(f"{sweep['fault']}" + (f" ({unit})" if unit else ""))
    ax.set_ylabel("collision rate (95% Wilson interval)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Collision rate against {sweep['fault']}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, Path(path))
