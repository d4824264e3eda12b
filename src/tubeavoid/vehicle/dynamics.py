"""Hexacopter 6-DOF rigid-body dynamics in NED, fixed-step RK4.

State vector ``x`` of shape (19,), all SI:

====================  =========  ==========================================
slice                 unit       content
====================  =========  ==========================================
``POS``  = 0:3        m          position of the centre of mass, NED
``VEL``  = 3:6        m/s        velocity, NED
``QUAT`` = 6:10       -          unit quaternion body FRD -> NED, scalar first
``OMEGA`` = 10:13     rad/s      body rates (p, q, r), body FRD
``ROTORS`` = 13:19    rad/s      rotor speeds, rotor 0 ... 5
====================  =========  ==========================================

Input ``u`` of shape (6,): commanded rotor speeds, rad/s.

Rotor ``i`` sits at azimuth ``60 i`` degrees from the body x axis at distance
``arm_length_m``; even rotors spin clockwise seen from above (positive about
body +z, which points down), odd ones counter-clockwise. Each rotor gives a
thrust ``k_T w^2`` along body -z and a reaction torque ``k_Q w^2`` about body z
opposite to its spin. Rotor gyroscopic and blade-flapping effects are left out:
they are small against the moments the attitude loop commands at these rates.

The derivative and the RK4 step are numba kernels (``cache=True``, no
fastmath) on float64 arrays, the constants of a :class:`VehicleParams` in one
float64 array: the simulator integrates 200 steps per simulated second, and
an interpreted step costs about 20 us. The kernels keep the operation order
of the float code they replaced, so the results are the same bit for bit.
:func:`hexacopter_derivative` and :func:`rk4_step` are their only entry
points besides the controller's tick (:mod:`tubeavoid.vehicle.model`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from tubeavoid.params import GRAVITY_MPS2, VehicleParams

__all__ = [
    "N_STATE",
    "N_ROTORS",
    "POS",
    "VEL",
    "QUAT",
    "OMEGA",
    "ROTORS",
    "rotor_layout",
    "allocation_matrix",
    "allocation_pinv",
    "hover_rotor_speed",
    "hexacopter_derivative",
    "rk4_step",
    "hover_state",
    "quat_to_rotmat",
    "quat_from_euler",
    "euler_from_quat",
    "tilt_angle",
]

N_STATE = 19
"""Length of the state vector."""
N_ROTORS = 6
"""Number of rotors."""
POS = slice(0, 3)
"""Position NED, m."""
VEL = slice(3, 6)
"""Velocity NED, m/s."""
QUAT = slice(6, 10)
"""Quaternion body FRD -> NED, scalar first."""
OMEGA = slice(10, 13)
"""Body rates FRD, rad/s."""
ROTORS = slice(13, 19)
"""Rotor speeds, rad/s."""


def rotor_layout(params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Rotor positions and spin directions.

    Parameters
    ----------
    params : VehicleParams
        Vehicle parameters (arm length, m).

    Returns
    -------
    positions : ndarray, shape (6, 3)
        Rotor hub positions in body FRD, m.
    spin : ndarray, shape (6,)
        +1 for a rotor spinning clockwise seen from above (positive about body
        +z), -1 for counter-clockwise.
    """
    az = np.deg2rad(60.0 * np.arange(N_ROTORS))
    pos = np.column_stack(
        [params.arm_length_m * np.cos(az), params.arm_length_m * np.sin(az), np.zeros(N_ROTORS)]
    )
    # Exact zeros where cos/sin of multiples of 60 degrees are zero keep the
    # hover moments exactly zero rather than 1e-17.
    pos[np.abs(pos) < 1e-12] = 0.0
    spin = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    return pos, spin


def allocation_matrix(params: VehicleParams) -> np.ndarray:
    """Map squared rotor speeds to total thrust and body moments.

    Parameters
    ----------
    params : VehicleParams
        Vehicle parameters.

    Returns
    -------
    ndarray, shape (4, 6)
        ``A`` with ``A @ w**2 = [T, Mx, My, Mz]``: total thrust T (N, along
        body -z) and moments about body FRD axes (N m); ``w`` in rad/s.
    """
    pos, spin = rotor_layout(params)
    kt, kq = params.thrust_coeff, params.drag_torque_coeff
    # r x (0, 0, -T): a rotor on the right (y > 0) lifting rolls left (-Mx),
    # a rotor in front (x > 0) lifting pitches the nose up (+My).
    return np.vstack(
        [
            np.full(N_ROTORS, kt),
            -kt * pos[:, 1],
            kt * pos[:, 0],
            -kq * spin,  # reaction torque opposes the spin
        ]
    )


def allocation_pinv(params: VehicleParams) -> np.ndarray:
    """Minimum-norm inverse of :func:`allocation_matrix`.

    Returns
    -------
    ndarray, shape (6, 4)
        ``B`` with ``w**2 = B @ [T, Mx, My, Mz]`` (rad^2/s^2 from N, N m).
    """
    return np.linalg.pinv(allocation_matrix(params))


def hover_rotor_speed(params: VehicleParams) -> float:
    """Rotor speed at which the six rotors hold the weight, rad/s."""
    return math.sqrt(params.mass_kg * GRAVITY_MPS2 / (N_ROTORS * params.thrust_coeff))


class _Consts:
    """Per-VehicleParams constants of the compiled kernels.

    ``arr`` is the one float64 array the kernels read (layout in the ``_V_*``
    indices below); the attributes are the same values for Python callers.
    """

    __slots__ = (
        "params",
        "m",
        "inv_m",
        "cd_m",
        "ixx",
        "iyy",
        "izz",
        "inv_ixx",
        "inv_iyy",
        "inv_izz",
        "cw",
        "kt",
        "mx",
        "my",
        "mz",
        "inv_tau",
        "wmin",
        "wmax",
        "pinv",
        "arr",
    )

    def __init__(self, p: VehicleParams) -> None:
        if p.motor_time_constant_s <= 0.0:
            raise ValueError("motor_time_constant_s must be > 0")
        if p.mass_kg <= 0.0 or min(p.inertia_kgm2) <= 0.0:
            raise ValueError("mass and inertia must be > 0")
        a = allocation_matrix(p)
        self.params = p
        self.m = p.mass_kg
        self.inv_m = 1.0 / p.mass_kg
        self.cd_m = p.linear_drag_coeff_nspm / p.mass_kg
        self.ixx, self.iyy, self.izz = (float(v) for v in p.inertia_kgm2)
        self.inv_ixx, self.inv_iyy, self.inv_izz = (1.0 / self.ixx, 1.0 / self.iyy, 1.0 / self.izz)
        self.cw = p.angular_drag_coeff_nmsprad
        self.kt = p.thrust_coeff
        self.mx = tuple(a[1].tolist())
        self.my = tuple(a[2].tolist())
        self.mz = tuple(a[3].tolist())
        self.inv_tau = 1.0 / p.motor_time_constant_s
        self.wmin = p.rotor_speed_min_radps
        self.wmax = p.rotor_speed_max_radps
        self.pinv = tuple(tuple(r) for r in np.linalg.pinv(a).tolist())
        arr = np.empty(_V_LEN)
        arr[:_V_MX] = (
            self.kt, self.inv_m, self.cd_m, self.ixx, self.iyy, self.izz,
            self.inv_ixx, self.inv_iyy, self.inv_izz, self.cw, self.inv_tau,
        )  # fmt: skip
        arr[_V_MX : _V_MX + 6] = self.mx
        arr[_V_MY : _V_MY + 6] = self.my
        arr[_V_MZ : _V_MZ + 6] = self.mz
        arr[_V_M], arr[_V_WMIN], arr[_V_WMAX] = self.m, self.wmin, self.wmax
        arr[_V_PINV:] = [v for row in self.pinv for v in row]
        arr.flags.writeable = False
        self.arr = arr


# Layout of _Consts.arr: kt, 1/m, c_d/m, Ixx, Iyy, Izz, 1/Ixx, 1/Iyy, 1/Izz,
# c_w, 1/tau at 0..10; the moment rows of the allocation matrix (Mx, My, Mz
# per squared rotor speed); mass, rotor-speed limits; the pseudo-inverse
# (6, 4) row by row (rotor 0 first).
_V_MX, _V_MY, _V_MZ = 11, 17, 23
_V_M, _V_WMIN, _V_WMAX = 29, 30, 31
_V_PINV = 32
_V_LEN = _V_PINV + 24


@functools.lru_cache(maxsize=64)
def _consts(p: VehicleParams) -> _Consts:
    """The kernels' constants of ``p``, built once per distinct parameter value."""
    return _Consts(p)


@njit(cache=True)
def _deriv(x: np.ndarray, u: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
    """State derivative at ``x`` (19,) into ``out`` (19,); ``u`` already clipped
    to the rotor limits, ``c`` the vehicle constants. Position is not read (the
    derivative does not depend on it)."""
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    w0, w1, w2, w3, w4, w5 = x[13], x[14], x[15], x[16], x[17], x[18]
    kt, inv_m, cd = c[0], c[1], c[2]
    ixx, iyy, izz, inv_ixx, inv_iyy, inv_izz = c[3], c[4], c[5], c[6], c[7], c[8]
    cw, it = c[9], c[10]
    s0, s1, s2, s3, s4, s5 = w0 * w0, w1 * w1, w2 * w2, w3 * w3, w4 * w4, w5 * w5
    thrust = kt * (s0 + s1 + s2 + s3 + s4 + s5)
    a, b, d = _V_MX, _V_MY, _V_MZ
    mx = c[a] * s0 + c[a + 1] * s1 + c[a + 2] * s2 + c[a + 3] * s3 + c[a + 4] * s4 + c[a + 5] * s5
    my = c[b] * s0 + c[b + 1] * s1 + c[b + 2] * s2 + c[b + 3] * s3 + c[b + 4] * s4 + c[b + 5] * s5
    mz = c[d] * s0 + c[d + 1] * s1 + c[d + 2] * s2 + c[d + 3] * s3 + c[d + 4] * s4 + c[d + 5] * s5
    # Thrust along body -z: world force is -T times the third column of R(q).
    tm = thrust * inv_m
    out[0], out[1], out[2] = vx, vy, vz
    out[3] = -tm * 2.0 * (qx * qz + qw * qy) - cd * vx
    out[4] = -tm * 2.0 * (qy * qz - qw * qx) - cd * vy
    out[5] = GRAVITY_MPS2 - tm * (1.0 - 2.0 * (qx * qx + qy * qy)) - cd * vz
    # q_dot = q (x) (0, omega) / 2, body rates.
    out[6] = -0.5 * (qx * p + qy * q + qz * r)
    out[7] = 0.5 * (qw * p + qy * r - qz * q)
    out[8] = 0.5 * (qw * q + qz * p - qx * r)
    out[9] = 0.5 * (qw * r + qx * q - qy * p)
    # Euler's equations with principal inertia: J w_dot = M - w x J w - c w.
    out[10] = (mx - (izz - iyy) * q * r - cw * p) * inv_ixx
    out[11] = (my - (ixx - izz) * r * p - cw * q) * inv_iyy
    out[12] = (mz - (iyy - ixx) * p * q - cw * r) * inv_izz
    out[13], out[14], out[15] = (u[0] - w0) * it, (u[1] - w1) * it, (u[2] - w2) * it
    out[16], out[17], out[18] = (u[3] - w3) * it, (u[4] - w4) * it, (u[5] - w5) * it


@njit(cache=True)
def _clip_u(u: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Rotor command clipped to the rotor-speed limits, rad/s (NaN passes)."""
    lo, hi = c[_V_WMIN], c[_V_WMAX]
    out = np.empty(6)
    for i in range(6):
        v = u[i]
        out[i] = lo if v < lo else hi if v > hi else v
    return out


@njit(cache=True)
def _rk4_into(
    x: np.ndarray, u: np.ndarray, dt: float, c: np.ndarray, out: np.ndarray
) -> None:
    """One RK4 step into ``out`` (19,), the clipped rotor command ``u`` held
    over the step; quaternion renormalised.

    Stage state ``x + h k`` element by element (position is not formed: the
    derivative does not read it), in the operation order of the float code
    this kernel replaced, bit for bit.
    """
    h2 = 0.5 * dt
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    s = np.empty(N_STATE)
    s[0], s[1], s[2] = x[0], x[1], x[2]
    _deriv(x, u, c, k1)
    for i in range(3, N_STATE):
        s[i] = x[i] + h2 * k1[i]
    _deriv(s, u, c, k2)
    for i in range(3, N_STATE):
        s[i] = x[i] + h2 * k2[i]
    _deriv(s, u, c, k3)
    for i in range(3, N_STATE):
        s[i] = x[i] + dt * k3[i]
    _deriv(s, u, c, k4)
    h6 = dt / 6.0
    for i in range(N_STATE):
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    qw, qx, qy, qz = out[6], out[7], out[8], out[9]
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    out[6], out[7], out[8], out[9] = qw * inv, qx * inv, qy * inv, qz * inv


@njit(cache=True)
def _derivative_kernel(x: np.ndarray, u: np.ndarray, c: np.ndarray) -> np.ndarray:
    """dx/dt of :func:`hexacopter_derivative` (``u`` clipped here)."""
    out = np.empty(N_STATE)
    _deriv(x, _clip_u(u, c), c, out)
    return out


@njit(cache=True)
def _rk4_kernel(x: np.ndarray, u: np.ndarray, dt: float, c: np.ndarray) -> np.ndarray:
    """The state of :func:`rk4_step` (``u`` clipped here)."""
    out = np.empty(N_STATE)
    _rk4_into(x, _clip_u(u, c), dt, c, out)
    return out


def _f64(v: object) -> np.ndarray:
    """``v`` as the kernels' one argument type: a writeable, C-contiguous float64 array."""
    a = np.ascontiguousarray(v, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def hexacopter_derivative(
    t: float, x: np.ndarray, u: np.ndarray, params: VehicleParams
) -> np.ndarray:
    """Time derivative of the hexacopter state (python-control style).

    Parameters
    ----------
    t : float
        Time, s (unused: the model is time-invariant).
    x : ndarray, shape (19,)
        State, layout in the module docstring (NED, SI).
    u : ndarray, shape (6,)
        Commanded rotor speeds, rad/s; clipped to the rotor-speed limits.
    params : VehicleParams
        Vehicle parameters.

    Returns
    -------
    ndarray, shape (19,)
        dx/dt in the units of ``x`` per second.
    """
    xa, ua = _f64(x), _f64(u)
    if xa.shape != (N_STATE,) or ua.shape != (N_ROTORS,):
        raise ValueError(f"expected x (19,) and u (6,), got {xa.shape} and {ua.shape}")
    return _derivative_kernel(xa, ua, _consts(params).arr)


def rk4_step(x: np.ndarray, u: np.ndarray, dt: float, params: VehicleParams) -> np.ndarray:
    """Advance the state by one classical Runge-Kutta step.

    Parameters
    ----------
    x : ndarray, shape (19,)
        State at the start of the step (NED, SI).
    u : ndarray, shape (6,)
        Commanded rotor speeds, rad/s, held over the step (clipped to the
        rotor-speed limits).
    dt : float
        Step, s (0.005 s in the simulator).
    params : VehicleParams
        Vehicle parameters.

    Returns
    -------
    ndarray, shape (19,)
        State at ``t + dt``, quaternion renormalised to unit length.
    """
    xa, ua = _f64(x), _f64(u)
    if xa.shape != (N_STATE,) or ua.shape != (N_ROTORS,):
        raise ValueError(f"expected x (19,) and u (6,), got {xa.shape} and {ua.shape}")
    return _rk4_kernel(xa, ua, float(dt), _consts(params).arr)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion body FRD -> NED from Z-Y-X Euler angles.

    Parameters
    ----------
    roll, pitch, yaw : float
        Euler angles, rad (yaw about NED down, then pitch, then roll).

    Returns
    -------
    ndarray, shape (4,)
        Unit quaternion, scalar first.
    """
    return np.array(_quat_from_euler(roll, pitch, yaw))


def _quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    return _quat_from_roll_pitch(roll, pitch, math.cos(0.5 * yaw), math.sin(0.5 * yaw))


@njit(cache=True)
def _quat_from_roll_pitch(
    roll: float, pitch: float, cy: float, sy: float
) -> tuple[float, float, float, float]:
    """Z-Y-X quaternion with the yaw's half-angle cosine and sine given (the
    controller holds yaw, so it computes them once); compiled, the controller
    kernel calls it."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion.

    Parameters
    ----------
    q : array_like, shape (4,)
        Quaternion body FRD -> NED, scalar first (normalised here).

    Returns
    -------
    ndarray, shape (3, 3)
        ``R`` with ``v_ned = R @ v_body``.
    """
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """Z-Y-X Euler angles of a quaternion.

    Parameters
    ----------
    q : array_like, shape (4,)
        Unit quaternion body FRD -> NED, scalar first.

    Returns
    -------
    roll, pitch, yaw : float
        rad; roll and yaw in (-pi, pi], pitch in [-pi/2, pi/2].
    """
    w, x, y, z = (float(v) for v in q)
    return _euler_from_quat(w, x, y, z)


def _euler_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def tilt_angle(q: np.ndarray) -> float:
    """Angle between body z and world z (NED down), rad.

    Parameters
    ----------
    q : array_like, shape (4,)
        Unit quaternion body FRD -> NED, scalar first.
    """
    _, x, y, _ = (float(v) for v in q)
    c = 1.0 - 2.0 * (x * x + y * y)
    return math.acos(1.0 if c > 1.0 else -1.0 if c < -1.0 else c)


def hover_state(
    position: np.ndarray, yaw_rad: float = 0.0, params: VehicleParams | None = None
) -> np.ndarray:
    """State at rest, level, rotors at hover speed.

    Parameters
    ----------
    position : array_like, shape (3,)
        Position NED, m.
    yaw_rad : float
        Heading, rad from north.
    params : VehicleParams, optional
        Vehicle parameters (defaults if None).

    Returns
    -------
    ndarray, shape (19,)
        State vector (layout in the module docstring).
    """
    params = VehicleParams() if params is None else params
    pos = np.asarray(position, dtype=float)
    if pos.shape != (3,):
        raise ValueError(f"position must have shape (3,), got {pos.shape}")
    x = np.zeros(N_STATE)
    x[POS] = pos
    x[QUAT] = _quat_from_euler(0.0, 0.0, yaw_rad)
    x[ROTORS] = hover_rotor_speed(params)
    return x
