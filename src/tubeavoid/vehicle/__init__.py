"""Hexacopter dynamics (6-DOF, RK4) and its cascaded position controller.

:class:`Hexacopter` is the model object the simulation loop flies (its
:meth:`~Hexacopter.advance` is one control tick); the functions below are its
pure, array-based operations.

See :mod:`tubeavoid.vehicle.dynamics` for the state layout (NED, SI) and
:mod:`tubeavoid.vehicle.control` for the controller (paper Sec. II-B).
"""

from tubeavoid.vehicle.control import ControlCommand, position_control
from tubeavoid.vehicle.dynamics import (
    N_ROTORS,
    N_STATE,
    OMEGA,
    POS,
    QUAT,
    ROTORS,
    VEL,
    allocation_matrix,
    allocation_pinv,
    euler_from_quat,
    hexacopter_derivative,
    hover_rotor_speed,
    hover_state,
    quat_from_euler,
    quat_to_rotmat,
    rk4_step,
    rotor_layout,
    tilt_angle,
)
from tubeavoid.vehicle.model import Hexacopter, VehicleTick

__all__ = [
    "ControlCommand",
    "Hexacopter",
    "VehicleTick",
    "position_control",
    "N_ROTORS",
    "N_STATE",
    "POS",
    "VEL",
    "QUAT",
    "OMEGA",
    "ROTORS",
    "allocation_matrix",
    "allocation_pinv",
    "euler_from_quat",
    "hexacopter_derivative",
    "hover_rotor_speed",
    "hover_state",
    "quat_from_euler",
    "quat_to_rotmat",
    "rk4_step",
    "rotor_layout",
    "tilt_angle",
]
