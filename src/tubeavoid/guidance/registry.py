"""The one registry of guidance algorithms: name -> law, parameter group, help.

Everything that offers a choice of algorithm reads it from here: the CLI's
``--algorithm`` and the campaign's ``--algorithms`` (choices and help text),
:class:`tubeavoid.avoider.Avoider`, the simulation loop and the README's
list. Adding an algorithm means one module with a pure function
``f(uav_position, uav_velocity, goal, obstacles, params=...) ->
GuidanceDecision`` (NED, SI; see :mod:`tubeavoid.guidance.tube`) plus one
:class:`GuidanceLaw` entry below.

A law's parameters are one group of :class:`tubeavoid.params.AllParams`
(``params_group``); :meth:`GuidanceLaw.bind` takes the run's ``AllParams`` and
returns the law with its parameters fixed, resolving the values that follow
other groups (eq. (13)'s ``v_avg`` follows ``control.cruise_speed_mps``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tubeavoid.guidance.cone import cone_aiming_point
from tubeavoid.guidance.orca import orca_aiming_point
from tubeavoid.guidance.tube import tube_aiming_point
from tubeavoid.guidance.tube_safe import tube_safe_aiming_point
from tubeavoid.guidance.vo import vo_aiming_point
from tubeavoid.params import AllParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

__all__ = [
    "ALGORITHMS",
    "DEFAULT_ALGORITHM",
    "GuidanceLaw",
    "REGISTRY",
    "BoundLaw",
    "algorithm_help",
    "get_law",
]

BoundLaw = Callable[[np.ndarray, np.ndarray, np.ndarray, list[ObstacleEstimate]], GuidanceDecision]
"""A law with its parameters bound: ``f(uav_position, uav_velocity, goal,
obstacles) -> GuidanceDecision`` (NED, SI)."""


@dataclass(frozen=True)
class GuidanceLaw:
    """One registered guidance algorithm.

    Attributes
    ----------
    name : str
        Registry key, as given to ``--algorithm`` and ``Avoider(algorithm=...)``.
    summary : str
        One line for help texts and the README.
    params_group : str or None
        Field of :class:`~tubeavoid.params.AllParams` holding its parameters
        (None: the law has none).
    binder : callable or None
        ``binder(params: AllParams) -> BoundLaw``; None for "none" (no
        guidance: the vehicle flies to the goal).
    pipeline : callable or None
        ``pipeline(params) -> AllParams``: the parameters the onboard pipeline
        runs with for this law (a law may change tracking options, e.g.
        coasting); None: ``params`` as given.
    """

    name: str
    summary: str
    params_group: str | None
    binder: Callable[[AllParams], BoundLaw] | None
    pipeline: Callable[[AllParams], AllParams] | None = None

    def pipeline_params(self, params: AllParams) -> AllParams:
        """The parameters the Avoider's perception and tracking use with this law."""
        return params if self.pipeline is None else self.pipeline(params)

    def bind(self, params: AllParams) -> BoundLaw | None:
        """The law with ``params``' values bound, or None for "none"."""
        return None if self.binder is None else self.binder(params)


def _tube_params(params: AllParams):
    """The run's TubeParams with eq. (13)'s v_avg resolved (the cruise speed unless set)."""
    return dataclasses.replace(params.guidance, v_avg=params.guidance_speed_mps)


def _bind_tube(params: AllParams) -> BoundLaw:
    prm = _tube_params(params)

    def tube(p, v, g, obstacles):
        return tube_aiming_point(p, v, g, obstacles, params=prm)

    return tube


def _bind_cone(params: AllParams) -> BoundLaw:
    prm = params.cone

    def cone(p, v, g, obstacles):
        return cone_aiming_point(p, v, g, obstacles, params=prm)

    return cone


def _bind_tube_safe(params: AllParams) -> BoundLaw:
    prm = _tube_params(params)
    safe = params.tube_safe.resolved(params.control, params.tracking)

    def tube_safe(p, v, g, obstacles):
        return tube_safe_aiming_point(p, v, g, obstacles, params=prm, safe=safe)

    return tube_safe


def _tube_safe_pipeline(params: AllParams) -> AllParams:
    """Coast occluded tracks longer, use tracks earlier and hold on stale
    scans (TubeSafeParams)."""
    safe, tr = params.tube_safe, params.tracking
    tracking = dataclasses.replace(
        tr,
        max_coast_s=max(tr.max_coast_s, safe.occlusion_coast_s),
        stale_scan_hold_s=safe.stale_scan_hold_s,
        young_tracks_after_s=safe.track_usable_s if safe.track_usable_s > 0.0 else None,
    )
    return dataclasses.replace(params, tracking=tracking)


def _bind_vo(params: AllParams) -> BoundLaw:
    prm = params.vo.resolved(params.control)

    def vo(p, v, g, obstacles):
        return vo_aiming_point(p, v, g, obstacles, params=prm)

    return vo


def _bind_orca(params: AllParams) -> BoundLaw:
    prm = params.orca.resolved(params.control)

    def orca(p, v, g, obstacles):
        return orca_aiming_point(p, v, g, obstacles, params=prm)

    return orca


REGISTRY: dict[str, GuidanceLaw] = {
    law.name: law
    for law in (
        GuidanceLaw(
            "tube",
            "the paper's bounding tube (eqs. 2-14, Tables 1-2)",
            "guidance",
            _bind_tube,
        ),
        GuidanceLaw(
            "cone",
            "the paper's previous algorithm [24]: collision cone (baseline)",
            "cone",
            _bind_cone,
        ),
        GuidanceLaw(
            "tube-safe",
            "the bounding tube with clearance slack, a lead-time check, full-speed "
            "escape, longer coasting and a stale-scan hold",
            "tube_safe",
            _bind_tube_safe,
            _tube_safe_pipeline,
        ),
        GuidanceLaw(
            "vo",
            "peer: 3-D velocity-obstacle sampler, tilt-limited reachable velocities",
            "vo",
            _bind_vo,
        ),
        GuidanceLaw(
            "orca",
            "peer: ORCA-3D (RVO2-3D's linear program), full responsibility",
            "orca",
            _bind_orca,
        ),
        GuidanceLaw("none", "no avoidance: fly straight to the goal", None, None),
    )
}
"""Every guidance algorithm, by name, in the order help texts list them."""

ALGORITHMS: tuple[str, ...] = tuple(REGISTRY)
"""Registered algorithm names."""

DEFAULT_ALGORITHM = "tube-safe"
"""Algorithm of ``tubeavoid run``, ``tubeavoid campaign`` and ``Avoider()``."""


def get_law(name: str) -> GuidanceLaw:
    """The registered law called ``name``.

    Raises
    ------
    ValueError
        If no law has that name (the message lists the valid ones).
    """
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"algorithm must be one of {', '.join(ALGORITHMS)}, got {name!r}"
        ) from None


def algorithm_help() -> str:
    """One line per algorithm, ``name: summary``, for CLI help texts."""
    return "; ".join(f"{law.name}: {law.summary}" for law in REGISTRY.values())
