"""The simulation loop and its result."""

from tubeavoid.sim.loop import ALGORITHMS, simulate
from tubeavoid.sim.result import RunResult

__all__ = ["ALGORITHMS", "RunResult", "simulate"]
