"""The hexacopter as one public model object: dynamics, controller, RK4 step.

:class:`Hexacopter` holds the derived constants of its
:class:`~tubeavoid.params.VehicleParams` and
:class:`~tubeavoid.params.ControllerParams` (allocation inverse, inertia terms,
gains, tilt limit) and offers the vehicle's operations on the state layout of
:mod:`tubeavoid.vehicle.dynamics` (NED, SI). The simulation loop, the tests
and users call the same object; as in python-control, where ``_rhs`` sits
beside ``dynamics``, the float kernels stay private inside it:
:meth:`Hexacopter.advance` is the loop's tick (controller, then one RK4 step
with the rotor command held) on a list of 19 floats, bit for bit the public
:meth:`control` + :meth:`rk4_step` without their array wrappers.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from tubeavoid.params import ControllerParams, VehicleParams
from tubeavoid.vehicle.control import ControlCommand, _control, _ctrl_consts, position_control
from tubeavoid.vehicle.dynamics import (
    _clip_u,
    _consts,
    _rk4,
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

        The simulation loop's fast path: ``state`` is a list of 19 floats
        (NED, SI) and ``desired_position`` three finite floats (NED, m),
        neither validated. Equal, bit for bit, to ``rk4_step(x,
        control(x, desired).rotor_speed_cmd, dt_s)``.

        Returns
        -------
        VehicleTick
            The new state (list of floats) and the step's attitude command.
        """
        c, k = self._c, self._k
        xd, yd, zd = desired_position
        w, _, roll_c, pitch_c, *_ = _control(state, xd, yd, zd, c, k)
        return VehicleTick(_rk4(state, _clip_u(w, c), dt_s, c), (roll_c, pitch_c, k.yaw))
