"""The hexacopter as one public model object: dynamics, controller, RK4 step.

:class:`Hexacopter` holds the derived constants of its
:class:`~tubeavoid.params.VehicleParams` and
:class:`~tubeavoid.params.ControllerParams` (allocation inverse, inertia terms,
gains, tilt limit; each a float64 array for the compiled kernels) and offers
the vehicle's operations on the state layout of
:mod:`tubeavoid.vehicle.dynamics` (NED, SI). The simulation loop, the tests
and users call the same object and the same numba kernels (``cache=True``, no
fastmath): :meth:`Hexacopter.advance` is one tick (controller, then one RK4
step with the rotor command held), bit for bit the public :meth:`control` +
:meth:`rk4_step`; the loop flies the ticks between two scans in one call of
the same kernel (``_advance_block``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit

from tubeavoid.params import ControllerParams, VehicleParams
from tubeavoid.vehicle.control import (
    _K_YAW,
    _O_LEN,
    _O_PITCH,
    _O_ROLL,
    ControlCommand,
    _control,
    _ctrl_consts,
    position_control,
)
from tubeavoid.vehicle.dynamics import (
    N_STATE,
    _clip_u,
    _consts,
    _f64,
    _rk4_into,
    hexacopter_derivative,
    hover_state,
    rk4_step,
)

__all__ = ["Hexacopter", "VehicleTick"]


class VehicleTick(NamedTuple):
    """Result of one :meth:`Hexacopter.advance`.

    Attributes
    ----------
    state : list of float, length 19
        State after the step (layout of :mod:`tubeavoid.vehicle.dynamics`,
        NED, SI).
    attitude_cmd : tuple of float
        Commanded (roll, pitch, yaw) of the step, rad (Z-Y-X Euler, body FRD
        -> NED).
    """

    state: list[float]
    attitude_cmd: tuple[float, float, float]


class Hexacopter:
    """A 6-rotor vehicle with its cascaded PD position and attitude controller.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        Rigid body and rotors (default: the 2 kg hexacopter).
    control : ControllerParams, optional
        Gains and limits (default: 3.4 m/s cruise, 20 degree tilt limit).
    """

    def __init__(
        self, vehicle: VehicleParams | None = None, control: ControllerParams | None = None
    ) -> None:
        self.vehicle = vehicle if vehicle is not None else VehicleParams()
        self.control_params = control if control is not None else ControllerParams()
        self._c = _consts(self.vehicle)
        self._k = _ctrl_consts(self.control_params)

    @property
    def yaw_rad(self) -> float:
        """Held heading, rad from north (``ControllerParams.yaw_deg``)."""
        return self._k.yaw

    def hover_state(self, position: np.ndarray) -> np.ndarray:
        """State at rest at ``position`` (NED, m), level, at the held heading,
        rotors at hover speed; shape (19,)."""
        return hover_state(position, self._k.yaw, self.vehicle)

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt of state ``x`` (19,) under rotor command ``u`` (6,), rad/s (clipped)."""
        return hexacopter_derivative(0.0, x, u, self.vehicle)

    def rk4_step(self, x: np.ndarray, u: np.ndarray, dt_s: float) -> np.ndarray:
        """State ``dt_s`` seconds later, rotor command ``u`` (rad/s) held; shape (19,)."""
        return rk4_step(x, u, dt_s, self.vehicle)

    def control(self, x: np.ndarray, desired_position: np.ndarray) -> ControlCommand:
        """One controller call: rotor command toward ``desired_position`` (NED, m)."""
        return position_control(x, desired_position, self.control_params, self.vehicle)

    def advance(
        self, state: Sequence[float], desired_position: Sequence[float], dt_s: float
    ) -> VehicleTick:
        """One control tick: controller, then an RK4 step of ``dt_s`` s.

        ``state`` holds 19 floats (NED, SI; ValueError otherwise) and
        ``desired_position`` three finite floats (NED, m, not validated). Equal, bit for bit, to
        ``rk4_step(x, control(x, desired).rotor_speed_cmd, dt_s)``: the same
        compiled controller and RK4 kernels in one call.

        Returns
        -------
        VehicleTick
            The new state (list of floats) and the step's attitude command.
        """
        xd, yd, zd = desired_position
        x = _f64(state)
        if x.shape != (N_STATE,):  # the kernel does not check bounds
            raise ValueError(f"state must have 19 elements, got shape {x.shape}")
        states, att = np.empty((1, N_STATE)), np.empty((1, 3))
        _block(
            x, float(xd), float(yd), float(zd), float(dt_s), self._c.arr,
            self._k.arr, _NO_CENTERS, _NO_RADII, 0.0, _NO_GOAL, 0.0, False, states, att,
        )  # one tick: the loop's kernel with nothing to test
        return VehicleTick(states[0].tolist(), (float(att[0, 0]), float(att[0, 1]), self._k.yaw))

    def _advance_block(
        self,
        state: np.ndarray,
        desired_position: tuple[float, float, float],
        dt_s: float,
        n: int,
        centers: np.ndarray,
        radii: np.ndarray,
        body_radius_m: float,
        goal: np.ndarray,
        goal_tolerance_m: float,
        nan_min: bool,
    ) -> tuple[np.ndarray, np.ndarray, int, int]:
        """``n`` ticks of :meth:`advance` toward one setpoint in one compiled call,
        with the simulation loop's sphere and goal tests of the ticks in between.

        The loop's block between two sensor ticks (the setpoint changes only
        there). Tick ``i`` of the block (0 ... n-1) starts from the state
        ``state`` for i = 0, else ``states[i - 1]``. Ticks 1 ... n-1 are
        tested as the loop tests a tick: separation to the spheres of
        ``centers[i - 1]`` (centre distance minus radius, m, the smallest of
        them, NaN-propagating as ``np.min`` when ``nan_min``, else as Python's
        ``min``) below ``body_radius_m`` is a collision; within
        ``goal_tolerance_m`` of ``goal`` (NED, m) is the goal. The block stops
        at the first such tick.

        Returns
        -------
        states : ndarray, shape (n, 19)
            State after each tick (rows past the stop are not written).
        attitude : ndarray, shape (n, 3)
            Roll, pitch, yaw command of each tick, rad.
        stop : int
            The tick of the block with the event, or ``n`` without one.
        event : int
            1: sphere collision, 2: goal, 0: none.
        """
        states = np.empty((n, N_STATE))
        att = np.empty((n, 3))
        xd, yd, zd = desired_position
        stop, event = _block(
            _f64(state), float(xd), float(yd), float(zd),
            float(dt_s), self._c.arr, self._k.arr, _f64(centers), _f64(radii),
            float(body_radius_m), _f64(goal), float(goal_tolerance_m), bool(nan_min), states, att,
        )
        return states, att, stop, event


_NO_CENTERS = np.zeros((0, 0, 3))
_NO_RADII = np.zeros(0)
_NO_GOAL = np.zeros(3)


@njit(cache=True)
def sphere_gap(px: float, py: float, pz: float, centers: np.ndarray, radii: np.ndarray,
               nan_min: bool) -> float:  # fmt: skip
    """Least separation (m) of the point ``(px, py, pz)`` (NED, m) from the spheres
    ``centers`` (m, 3) and ``radii`` (m,), m >= 1: the first of the least
    (Python's ``min``), or with ``nan_min`` NaN as soon as one is NaN (numpy's
    ``min``); the simulation loop's collision test, at every tick."""
    sep_min = 0.0
    for j in range(radii.shape[0]):
        dx, dy, dz = centers[j, 0] - px, centers[j, 1] - py, centers[j, 2] - pz
        sep = math.sqrt(dx * dx + dy * dy + dz * dz) - radii[j]
        if j == 0 or sep < sep_min:
            sep_min = sep
        elif nan_min and sep != sep:
            sep_min = sep
        if nan_min and sep_min != sep_min:
            break
    return sep_min


@njit(cache=True)
def _block(
    x: np.ndarray, xd: float, yd: float, zd: float, dt: float, c: np.ndarray, k: np.ndarray,
    centers: np.ndarray, radii: np.ndarray, body_r: float, goal: np.ndarray, goal_tol: float,
    nan_min: bool, states: np.ndarray, att: np.ndarray,
) -> tuple[int, int]:
    """:meth:`Hexacopter._advance_block`'s kernel (the loop's per-tick tests in
    the operation order of the loop's float code)."""
    n = states.shape[0]
    m = radii.shape[0]
    cmd = np.empty(_O_LEN)
    gx, gy, gz = goal[0], goal[1], goal[2]
    yaw = k[_K_YAW]
    for i in range(n):
        if i > 0:
            s = states[i - 1]
            px, py, pz = s[0], s[1], s[2]
            if m > 0 and sphere_gap(px, py, pz, centers[i - 1], radii, nan_min) < body_r:
                return i, 1
            ex, ey, ez = gx - px, gy - py, gz - pz
            if math.sqrt(ex * ex + ey * ey + ez * ez) <= goal_tol:
                return i, 2
        s = x if i == 0 else states[i - 1]
        # One tick: controller, rotor clip, RK4 step.
        _control(s, xd, yd, zd, c, k, cmd)
        _rk4_into(s, _clip_u(cmd[0:6], c), dt, c, states[i])
        att[i, 0], att[i, 1], att[i, 2] = cmd[_O_ROLL], cmd[_O_PITCH], yaw
    return n, 0
