"""Cost of the vehicle tick: position_control + rk4_step at 200 Hz.

Run: ``python benchmarks/bench_vehicle.py``. Prints microseconds per call and
simulated seconds per wall second for the vehicle alone (target: one tick well
under 60 us, i.e. the vehicle alone far above 50x real time). The last rows are
one :meth:`tubeavoid.vehicle.Hexacopter.advance` a call, and the simulation
loop's own call: a scan period of 10 ticks in one call of the same compiled
kernel (``Hexacopter._advance_block``), per tick.
"""

from __future__ import annotations

import time

import numpy as np

from tubeavoid.params import ControllerParams, SimParams, VehicleParams
from tubeavoid.vehicle import (
    Hexacopter,
    hexacopter_derivative,
    hover_state,
    position_control,
    rk4_step,
)


def _best_of(fn, n: int, repeats: int = 5) -> float:
    """Best mean time per call over ``repeats`` batches of ``n`` calls, s."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def main() -> None:
    veh, ctrl, dt = VehicleParams(), ControllerParams(), SimParams().dt_s
    goal = np.array([30.0, 0.0, 0.0])
    x0 = hover_state(np.zeros(3), 0.0, veh)
    cmd0 = position_control(x0, goal, ctrl, veh)

    def deriv(n: int) -> None:
        for _ in range(n):
            hexacopter_derivative(0.0, x0, cmd0.rotor_speed_cmd, veh)

    def control(n: int) -> None:
        for _ in range(n):
            position_control(x0, goal, ctrl, veh)

    def step(n: int) -> None:
        for _ in range(n):
            rk4_step(x0, cmd0.rotor_speed_cmd, dt, veh)

    def flight(n: int) -> None:
        # A real closed-loop flight: the state evolves, branches are exercised.
        x = x0
        for _ in range(n):
            x = rk4_step(x, position_control(x, goal, ctrl, veh).rotor_speed_cmd, dt, veh)

    hexa = Hexacopter(veh, ctrl)
    goal_t = tuple(goal.tolist())

    def loop_flight(n: int) -> None:
        x = x0.tolist()
        for _ in range(n):
            x = hexa.advance(x, goal_t, dt).state

    every = SimParams().sensor_every_ticks
    no_centers, no_radii = np.zeros((every - 1, 0, 3)), np.zeros(0)

    def block_flight(n: int) -> None:
        # The simulation loop's call: one scan period (10 ticks) per call.
        x = x0
        for _ in range(n // every):
            states, *_ = hexa._advance_block(x, goal_t, dt, every, no_centers, no_radii,
                                             0.4, goal, 0.5, False)  # fmt: skip
            x = states[-1]

    n_flight = int(round(12.0 / dt))  # the 30 m obstacle-free flight
    rows = [
        ("hexacopter_derivative", _best_of(deriv, 2000)),
        ("position_control", _best_of(control, 2000)),
        ("rk4_step", _best_of(step, 2000)),
        ("tick in a 12 s, 30 m flight", _best_of(flight, n_flight, repeats=3)),
        ("tick (Hexacopter.advance)", _best_of(loop_flight, n_flight, repeats=3)),
        ("loop tick (10-tick block)", _best_of(block_flight, n_flight, repeats=3)),
    ]
    print(f"{'call':<32} {'us/call':>9}")
    for name, sec in rows:
        print(f"{name:<32} {sec * 1e6:9.2f}")
    tick = rows[-1][1]
    print(
        f"\nvehicle alone: {dt / tick:8.1f} simulated s per wall s "
        f"({1.0 / dt:.0f} ticks per simulated s, target tick < 60 us)"
    )


if __name__ == "__main__":
    main()
