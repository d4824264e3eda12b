"""One run of a campaign: the trial functions and the row they make."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from tubeavoid.campaign.config import REFERENCE
from tubeavoid.campaign.encounter import Encounter
from tubeavoid.campaign.results import METRIC_FIELDS

Trial = Callable[[Encounter, str, int], dict[str, Any]]
"""``trial(encounter, algorithm, seed) -> metrics``: keys of :data:`METRIC_FIELDS`."""


def simulate_trial(encounter: Encounter, algorithm: str, seed: int) -> dict[str, Any]:
    """Fly the encounter with :func:`tubeavoid.sim.simulate`; return its metrics.

    The straight flight (``"none"``) skips perception: none of its metrics
    depends on the tracks, and its flight and scans are the same either way.
    """
    from tubeavoid.sim import simulate

    result = simulate(
        encounter.scenario(), algorithm=algorithm, seed=seed, perception=algorithm != "none",
        log_candidates=0,  # rows keep only the summary; report replays fly again with the log
    )
    return metrics_from_summary(result.summary())


def kinematic_trial(encounter: Encounter, algorithm: str, seed: int) -> dict[str, Any]:
    """A simulator-free trial: the kinematic straight flight, whatever the algorithm.

    For dry runs of the campaign machinery and for tests: deterministic, about
    a millisecond per run, and specific to each encounter (its obstacles'
    true motion against :func:`~tubeavoid.campaign.generator.straight_flight`
    sampled every 5 ms).
    """
    import numpy as np

    from tubeavoid.campaign.config import GeneratorConfig
    from tubeavoid.campaign.kinematics import straight_arrival_time, straight_flight

    scen = encounter.scenario()
    g = GeneratorConfig()
    cruise = scen.params.control.cruise_speed_mps
    distance = float(np.linalg.norm(scen.goal - scen.uav_position))
    t_goal = straight_arrival_time(distance, cruise, g.straight_accel_mps2, g.straight_lag_s)
    t = np.arange(0.0, min(t_goal, scen.duration_s) + 1e-9, scen.params.sim.dt_s)
    path, _ = straight_flight(t, distance, cruise, g.straight_accel_mps2, g.straight_lag_s)
    if scen.obstacles:
        sep = np.min(
            [np.linalg.norm(o.positions(t) - path, axis=1) - o.radius for o in scen.obstacles],
            axis=0,
        )
    else:
        sep = np.full(t.size, np.inf)
    hit = np.nonzero(sep < scen.params.vehicle.body_radius_m)[0]
    end = int(hit[0]) if hit.size else t.size - 1
    min_sep = float(sep[: end + 1].min())
    return {
        "outcome": "collision" if hit.size else "goal_reached",
        "collided": bool(hit.size),
        "collision_time_s": round(float(t[end]), 3) if hit.size else None,
        "goal_time_s": None if hit.size else round(t_goal, 3),
        "min_separation_m": round(min_sep, 4) if np.isfinite(min_sep) else None,
        "max_tilt_deg": 0.0,
        "path_length_m": round(float(path[end, 0]) if hit.size else distance, 3),
        "sim_time_s": round(float(t[end]), 3),
        "decisions": 0,
        "avoid_decisions": 0,
        "first_avoid_s": None,
        "last_avoid_s": None,
        "fallbacks": 0,
    }


def metrics_from_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The :data:`METRIC_FIELDS` of a ``RunResult.summary()`` dict."""
    avoid = summary.get("avoidance", {})
    out = {k: summary.get(k) for k in METRIC_FIELDS if k in summary}
    for k in ("decisions", "avoid_decisions", "first_avoid_s", "last_avoid_s", "fallbacks"):
        out[k] = avoid.get(k)
    return out


@dataclass(frozen=True)
class Task:
    """One (encounter, algorithm) run, picklable for worker processes."""

    encounter: Encounter
    algorithm: str
    trial: Trial

    @property
    def key(self) -> tuple[str, str]:
        """``(encounter id, algorithm)``."""
        return (self.encounter.id, self.algorithm)


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task and build its result row (exceptions become an ``error`` row)."""
    enc = task.encounter
    t0 = time.perf_counter()
    error = ""
    try:
        if task.algorithm == REFERENCE:
            metrics = task.trial(enc.reference(), "none", enc.sim_seed)
        else:
            metrics = task.trial(enc, task.algorithm, enc.sim_seed)
    except Exception as exc:  # noqa: BLE001 - one failed run must not end a campaign
        metrics = {"outcome": "error"}
        error = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
    row: dict[str, Any] = {
        "encounter_id": enc.id,
        "encounter_class": enc.encounter_class,
        "designed_clear": enc.clear,
        "algorithm": task.algorithm,
        "seed": enc.sim_seed,
        "n_obstacles": 0 if task.algorithm == REFERENCE else len(enc.obstacles),
        "goal_distance_m": enc.goal_distance_m,
        "designed_min_separation_m": (
            None if task.algorithm == REFERENCE else enc.designed_min_separation_m
        ),
    }
    for k in METRIC_FIELDS:
        row[k] = metrics.get(k)
    row["error"] = error
    row["wall_time_s"] = round(time.perf_counter() - t0, 4)
    return row


