"""A generated encounter: its scenario file and what it was designed as."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field

from tubeavoid.scenario import Scenario, scenario_from_dict, scenario_to_toml


@dataclass(frozen=True)
class ObstacleDesign:
    """What the generator intended for one obstacle, from the kinematic check.

    Times in s from the start, distances in m (surface to vehicle centre).
    """

    kind: str
    crossing_time_s: float
    speed_mps: float
    min_separation_m: float
    min_separation_time_s: float
    enters_range_s: float
    warning_s: float
    maneuvering: bool


@dataclass(frozen=True)
class Encounter:
    """One generated encounter: its scenario file text and what it was designed as.

    Attributes
    ----------
    index : int
        Position in the campaign (0-based).
    id : str
        ``enc-00017``: the scenario name and the file stem.
    encounter_class : str
        One of :data:`CLASSES`.
    clear : bool
        Designed to pass clear (near miss) rather than on a collision course.
    sim_seed : int
        Seed of the simulation's generator for every algorithm (common random
        numbers across algorithms).
    toml : str
        The scenario file.
    goal_distance_m : float
        Start-to-goal distance, m.
    obstacles : tuple of ObstacleDesign
        Per obstacle, the design figures.
    """

    index: int
    id: str
    encounter_class: str
    clear: bool
    sim_seed: int
    toml: str
    goal_distance_m: float
    obstacles: tuple[ObstacleDesign, ...] = field(default=())

    def scenario(self) -> Scenario:
        """The scenario, parsed from :attr:`toml` (exactly what ``tubeavoid run`` flies)."""
        return scenario_from_dict(tomllib.loads(self.toml), source=f"{self.id}.toml")

    def reference(self) -> Encounter:
        """The same encounter with its obstacles removed (the straight-flight reference):
        the spheres and the static primitives; the ground stays (it is not in the way)."""
        scen = self.scenario()
        ground = scen.ground
        scen = dataclasses.replace(scen, obstacles=(), statics=() if ground is None else (ground,))
        return dataclasses.replace(self, toml=scenario_to_toml(scen), obstacles=())

    @property
    def designed_min_separation_m(self) -> float:
        """Least kinematic straight-flight separation over the obstacles, m."""
        return min((o.min_separation_m for o in self.obstacles), default=math.inf)


