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

The inner functions work on Python floats rather than small numpy arrays:
an array operation on three elements costs about a microsecond, a float
operation tens of nanoseconds, and the simulator integrates 200 steps per
simulated second.
"""

from __future__ import annotations

import functools
import math

import numpy as np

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
    """Per-VehicleParams constants for the float kernels."""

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
        "pinv_moments",
        "flat",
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
        # The moment columns of the inverse, row by row (rotor 0 first).
        self.pinv_moments = tuple(v for row in self.pinv for v in row[1:4])
        # Everything the float kernel needs, in the order it unpacks them.
        self.flat = (
            self.kt, self.inv_m, self.cd_m, self.ixx, self.iyy, self.izz,
            self.inv_ixx, self.inv_iyy, self.inv_izz, self.cw, self.inv_tau,
            *self.mx, *self.my, *self.mz,
        )  # fmt: skip


@functools.lru_cache(maxsize=64)
def _consts(p: VehicleParams) -> _Consts:
    """The float kernels' constants of ``p``, built once per distinct parameter value."""
    return _Consts(p)


def _deriv(x: list[float], u: list[float], c: _Consts) -> list[float]:
    """State derivative on floats; ``u`` already clipped to the rotor limits."""
    return list(_stage_deriv(x, None, 0.0, u, c.flat))


def _stage_deriv(
    x: list[float],
    k: tuple[float, ...] | None,
    h: float,
    u: list[float],
    flat: tuple[float, ...],
) -> tuple[float, ...]:
    """Derivative at the RK stage state ``x + h k`` (at ``x`` when k is None).

    The float kernel: the stage state is formed in locals (no list per stage)
    and the constants come in one flat tuple. The derivative does not depend
    on position, so position is not formed.
    """
    (_, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r, w0, w1, w2, w3, w4, w5) = x
    if k is not None:
        (_, _, _, e3, e4, e5, e6, e7, e8, e9, e10, e11, e12, e13, e14, e15, e16, e17, e18) = k
        vx, vy, vz = vx + h * e3, vy + h * e4, vz + h * e5
        qw, qx, qy, qz = qw + h * e6, qx + h * e7, qy + h * e8, qz + h * e9
        p, q, r = p + h * e10, q + h * e11, r + h * e12
        w0, w1, w2 = w0 + h * e13, w1 + h * e14, w2 + h * e15
        w3, w4, w5 = w3 + h * e16, w4 + h * e17, w5 + h * e18
    (kt, inv_m, cd, ixx, iyy, izz, inv_ixx, inv_iyy, inv_izz, cw, it,
     a0, a1, a2, a3, a4, a5, b0, b1, b2, b3, b4, b5, d0, d1, d2, d3, d4, d5) = flat  # fmt: skip
    u0, u1, u2, u3, u4, u5 = u
    s0, s1, s2, s3, s4, s5 = w0 * w0, w1 * w1, w2 * w2, w3 * w3, w4 * w4, w5 * w5
    thrust = kt * (s0 + s1 + s2 + s3 + s4 + s5)
    mx = a0 * s0 + a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4 + a5 * s5
    my = b0 * s0 + b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4 + b5 * s5
    mz = d0 * s0 + d1 * s1 + d2 * s2 + d3 * s3 + d4 * s4 + d5 * s5
    # Thrust along body -z: world force is -T times the third column of R(q).
    tm = thrust * inv_m
    return (
        vx, vy, vz,
        -tm * 2.0 * (qx * qz + qw * qy) - cd * vx,
        -tm * 2.0 * (qy * qz - qw * qx) - cd * vy,
        GRAVITY_MPS2 - tm * (1.0 - 2.0 * (qx * qx + qy * qy)) - cd * vz,
        # q_dot = q (x) (0, omega) / 2, body rates.
        -0.5 * (qx * p + qy * q + qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q + qz * p - qx * r),
        0.5 * (qw * r + qx * q - qy * p),
        # Euler's equations with principal inertia: J w_dot = M - w x J w - c w.
        (mx - (izz - iyy) * q * r - cw * p) * inv_ixx,
        (my - (ixx - izz) * r * p - cw * q) * inv_iyy,
        (mz - (iyy - ixx) * p * q - cw * r) * inv_izz,
        (u0 - w0) * it, (u1 - w1) * it, (u2 - w2) * it,
        (u3 - w3) * it, (u4 - w4) * it, (u5 - w5) * it,
    )  # fmt: skip


def _clip_u(u: list[float], c: _Consts) -> list[float]:
    lo, hi = c.wmin, c.wmax
    return [lo if v < lo else hi if v > hi else v for v in u]


def _rk4(x: list[float], u: list[float], dt: float, c: _Consts) -> list[float]:
    """One RK4 step on floats with the rotor command held over the step."""
    h2 = 0.5 * dt
    flat = c.flat
    k1 = _stage_deriv(x, None, 0.0, u, flat)
    k2 = _stage_deriv(x, k1, h2, u, flat)
    k3 = _stage_deriv(x, k2, h2, u, flat)
    k4 = _stage_deriv(x, k3, dt, u, flat)
    h6 = dt / 6.0
    xn = [
        a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
        for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
    ]
    qw, qx, qy, qz = xn[6:10]
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    xn[6:10] = [qw * inv, qx * inv, qy * inv, qz * inv]
    return xn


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
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape != (N_STATE,) or u.shape != (N_ROTORS,):
        raise ValueError(f"expected x (19,) and u (6,), got {x.shape} and {u.shape}")
    c = _consts(params)
    return np.array(_deriv(x.tolist(), _clip_u(u.tolist(), c), c))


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
    c = _consts(params)
    xl = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
    ul = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]
    if len(xl) != N_STATE or len(ul) != N_ROTORS:
        raise ValueError(f"expected x (19,) and u (6,), got {len(xl)} and {len(ul)}")
    return np.array(_rk4(xl, _clip_u(ul, c), float(dt), c))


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


def _quat_from_roll_pitch(
    roll: float, pitch: float, cy: float, sy: float
) -> tuple[float, float, float, float]:
    """Z-Y-X quaternion with the yaw's half-angle cosine and sine given (the
    controller holds yaw, so it computes them once)."""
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
