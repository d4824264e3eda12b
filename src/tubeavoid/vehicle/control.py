"""Cascaded position and attitude controller of the hexacopter (paper Sec. II-B).

Position loop: the position error (NED, m) times ``position_gain_per_s`` is a
velocity command, saturated in norm at ``cruise_speed_mps``; the velocity
error times ``velocity_gain_per_s`` is the acceleration command. Unsaturated
this is the PD law ``a = kv kp e - kv v`` of the paper's position loop; the
saturation is what makes a far goal be approached at cruise speed. A drag
feed-forward ``(c_d / m) v_cmd`` makes the vehicle hold the commanded speed
exactly instead of settling about 5 % below it.

Acceleration limits: the vertical component is clipped to
``max_vertical_accel_mps2`` first (altitude has priority), then the
horizontal component is scaled down, keeping its direction, so that the
thrust vector tilts at most ``max_tilt_deg``; roll and pitch commands are then
within the limit too, and are clipped to it as the paper states.

Attitude loop: quaternion error to the commanded (roll, pitch, yaw), PD to an
angular acceleration, body moments through the inertia with the gyroscopic
and rotational-drag terms cancelled, rotor speeds through the minimum-norm
inverse of the allocation matrix. When rotors saturate, moments are kept and
the collective thrust gives way; if even the moments do not fit, yaw moment is
reduced first, then roll and pitch moments are scaled together.

The controller is a pure function of the state and the desired position.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from tubeavoid.params import GRAVITY_MPS2, ControllerParams, VehicleParams
from tubeavoid.vehicle.dynamics import _Consts, _consts, _quat_from_roll_pitch

__all__ = ["ControlCommand", "position_control"]


@dataclass(frozen=True, slots=True)
class ControlCommand:
    """Output of one controller call.

    Attributes
    ----------
    rotor_speed_cmd : ndarray, shape (6,)
        Commanded rotor speeds, rad/s, within the rotor-speed limits.
    thrust_n : float
        Total thrust the rotor command produces, N (after saturation).
    attitude_cmd : ndarray, shape (3,)
        Commanded roll, pitch, yaw, rad (Z-Y-X Euler, body FRD -> NED).
    accel_cmd : ndarray, shape (3,)
        Acceleration asked of thrust and gravity after the limits, drag
        feed-forward included, NED, m/s^2 (the vehicle accelerates by this
        minus its drag, ``c_d v / m``).
    velocity_cmd : ndarray, shape (3,)
        Velocity command of the outer loop (saturated at cruise speed), NED, m/s.
    moment_cmd_nm : ndarray, shape (3,)
        Body moments the rotor command produces, body FRD, N m.
    saturated : bool
        A rotor limit changed the thrust or the moments.
    """

    rotor_speed_cmd: np.ndarray
    thrust_n: float
    attitude_cmd: np.ndarray
    accel_cmd: np.ndarray
    velocity_cmd: np.ndarray
    moment_cmd_nm: np.ndarray
    saturated: bool


class _CtrlConsts:
    __slots__ = ("params", "vmax", "kp", "kv", "tan_tilt", "tilt", "azmax", "kr", "kw", "yaw",
                 "ab", "v_lin", "d_off",
                 "cy", "sy", "cyh", "syh")  # fmt: skip

    def __init__(self, ctrl: ControllerParams) -> None:
        if ctrl.cruise_speed_mps <= 0.0 or not 0.0 < ctrl.max_tilt_deg < 90.0:
            raise ValueError("cruise_speed_mps must be > 0 and max_tilt_deg in (0, 90)")
        if not 0.0 <= ctrl.max_vertical_accel_mps2 < GRAVITY_MPS2:
            raise ValueError("max_vertical_accel_mps2 must be in [0, g)")
        self.params = ctrl
        self.vmax = ctrl.cruise_speed_mps
        self.kp = ctrl.position_gain_per_s
        # Square-root position loop: linear up to v_lin = a_b / kp, then
        # v = sqrt(2 a_b (d - d_off)) with d_off = a_b / (2 kp^2) (continuous).
        self.ab = ctrl.braking_accel_mps2
        self.v_lin = self.ab / self.kp if self.ab > 0.0 else math.inf
        self.d_off = self.ab / (2.0 * self.kp * self.kp)
        self.kv = ctrl.velocity_gain_per_s
        self.tilt = math.radians(ctrl.max_tilt_deg)
        self.tan_tilt = math.tan(self.tilt)
        self.azmax = ctrl.max_vertical_accel_mps2
        self.kr = tuple(float(v) for v in ctrl.attitude_gain_per_s2)
        self.kw = tuple(float(v) for v in ctrl.rate_gain_per_s)
        self.yaw = math.radians(ctrl.yaw_deg)
        self.cy, self.sy = math.cos(self.yaw), math.sin(self.yaw)
        self.cyh, self.syh = math.cos(0.5 * self.yaw), math.sin(0.5 * self.yaw)


@functools.lru_cache(maxsize=64)
def _ctrl_consts(p: ControllerParams) -> _CtrlConsts:
    """The controller kernel's constants of ``p``, built once per distinct value."""
    return _CtrlConsts(p)


def _spread(v: list[float]) -> float:
    return max(v) - min(v)


def _allocate(
    thrust: float, mx: float, my: float, mz: float, c: _Consts
) -> tuple[tuple[float, ...], bool]:
    """Squared rotor speeds for (T, M); moments before thrust, yaw last."""
    lo, hi = c.wmin * c.wmin, c.wmax * c.wmax
    (a0, b0, d0, a1, b1, d1, a2, b2, d2,
     a3, b3, d3, a4, b4, d4, a5, b5, d5) = c.pinv_moments  # fmt: skip
    m0 = a0 * mx + b0 * my + d0 * mz
    m1 = a1 * mx + b1 * my + d1 * mz
    m2 = a2 * mx + b2 * my + d2 * mz
    m3 = a3 * mx + b3 * my + d3 * mz
    m4 = a4 * mx + b4 * my + d4 * mz
    m5 = a5 * mx + b5 * my + d5 * mz
    m_lo, m_hi = min(m0, m1, m2, m3, m4, m5), max(m0, m1, m2, m3, m4, m5)
    saturated = False
    room = hi - lo
    if m_hi - m_lo > room:
        saturated = True
        b = c.pinv
        rp = [r1 * mx + r2 * my for _, r1, r2, _ in b]
        yw = [r3 * mz for _, _, _, r3 in b]
        if _spread(rp) >= room:
            # Even roll/pitch alone do not fit: scale them, drop yaw.
            s = room / _spread(rp)
            mom = [s * a for a in rp]
        else:
            # The spread is convex in the yaw scale: bisect for the largest fit.
            s_lo, s_hi = 0.0, 1.0
            for _ in range(12):
                s = 0.5 * (s_lo + s_hi)
                if _spread([a + s * y for a, y in zip(rp, yw, strict=True)]) <= room:
                    s_lo = s
                else:
                    s_hi = s
            mom = [a + s_lo * y for a, y in zip(rp, yw, strict=True)]
        m0, m1, m2, m3, m4, m5 = mom
        m_lo, m_hi = min(mom), max(mom)
    # A common shift of the squared speeds changes the thrust only (the moment
    # columns of the inverse sum to zero for the symmetric hexagon).
    col = thrust / (6.0 * c.kt)
    c_lo, c_hi = lo - m_lo, hi - m_hi
    if col < c_lo:
        col, saturated = c_lo, True
    elif col > c_hi:
        col, saturated = c_hi, True
    return (col + m0, col + m1, col + m2, col + m3, col + m4, col + m5), saturated


def position_control(
    x: np.ndarray,
    desired_position: np.ndarray,
    ctrl: ControllerParams,
    veh: VehicleParams,
) -> ControlCommand:
    """One tick of the cascaded position / attitude controller.

    Parameters
    ----------
    x : ndarray, shape (19,)
        Vehicle state (layout in :mod:`tubeavoid.vehicle.dynamics`, NED, SI).
    desired_position : array_like, shape (3,)
        Position setpoint from guidance (aiming point or goal), NED, m.
    ctrl : ControllerParams
        Controller gains and limits.
    veh : VehicleParams
        Vehicle parameters (mass, inertia, allocation, rotor limits).

    Returns
    -------
    ControlCommand
        Rotor-speed command and the intermediate commands.

    Raises
    ------
    ValueError
        If the state does not have 19 elements or the setpoint is not finite.
    """
    c = _consts(veh)
    k = _ctrl_consts(ctrl)
    xl = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
    if isinstance(desired_position, np.ndarray):
        xd, yd, zd = desired_position.tolist()
    else:
        xd, yd, zd = (float(v) for v in desired_position)
    if len(xl) != 19:
        raise ValueError(f"state must have 19 elements, got {len(xl)}")
    if not (math.isfinite(xd) and math.isfinite(yd) and math.isfinite(zd)):
        raise ValueError(f"desired position must be finite, got {(xd, yd, zd)}")
    (w, thrust, roll_c, pitch_c, ax, ay, az, vcx, vcy, vcz, mx, my, mz, saturated) = _control(
        xl, xd, yd, zd, c, k
    )
    return ControlCommand(
        rotor_speed_cmd=np.array(w),
        thrust_n=thrust,
        attitude_cmd=np.array((roll_c, pitch_c, k.yaw)),
        accel_cmd=np.array((ax, ay, az)),
        velocity_cmd=np.array((vcx, vcy, vcz)),
        moment_cmd_nm=np.array((mx, my, mz)),
        saturated=saturated,
    )


def _control(
    xl: list[float], xd: float, yd: float, zd: float, c: _Consts, k: _CtrlConsts
) -> tuple:
    """The controller on floats (validated inputs): :func:`position_control` without
    the arrays. Returns (rotor speeds list, thrust, roll_c, pitch_c, ax, ay, az,
    vcx, vcy, vcz, mx, my, mz, saturated); the simulation loop calls it directly.
    """
    (px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r) = xl[:13]

    # Outer loop: velocity command saturated at cruise speed.
    kp = k.kp
    vcx, vcy, vcz = kp * (xd - px), kp * (yd - py), kp * (zd - pz)
    vn = math.sqrt(vcx * vcx + vcy * vcy + vcz * vcz)
    if vn > k.v_lin:
        # Beyond the linear zone the speed is the one that can still stop at
        # the setpoint braking at a_b (ArduPilot's sqrt_controller).
        target = math.sqrt(2.0 * k.ab * (vn / kp - k.d_off))
        s = min(target, k.vmax) / vn
        vcx, vcy, vcz = vcx * s, vcy * s, vcz * s
    elif vn > k.vmax:
        s = k.vmax / vn
        vcx, vcy, vcz = vcx * s, vcy * s, vcz * s
    kv, cd = k.kv, c.cd_m
    ax = kv * (vcx - vx) + cd * vcx
    ay = kv * (vcy - vy) + cd * vcy
    az = kv * (vcz - vz) + cd * vcz
    az = -k.azmax if az < -k.azmax else k.azmax if az > k.azmax else az
    # Tilt cone: horizontal specific force at most (g - az) tan(max_tilt).
    up = GRAVITY_MPS2 - az
    ah = math.sqrt(ax * ax + ay * ay)
    ahmax = up * k.tan_tilt
    if ah > ahmax:
        s = ahmax / ah
        ax, ay = ax * s, ay * s

    # Thrust along body -z equal to m (a - g e3); Euler angles from its direction.
    thrust = c.m * math.sqrt(ax * ax + ay * ay + up * up)
    cy, sy = k.cy, k.sy
    axh = cy * ax + sy * ay
    ayh = -sy * ax + cy * ay
    pitch_c = math.atan2(-axh, up)
    roll_c = math.atan2(ayh, math.sqrt(axh * axh + up * up))
    tl = k.tilt
    pitch_c = -tl if pitch_c < -tl else tl if pitch_c > tl else pitch_c
    roll_c = -tl if roll_c < -tl else tl if roll_c > tl else roll_c

    # Attitude error q_e = conj(q) (x) q_d, in body axes.
    dw, dx, dy, dz = _quat_from_roll_pitch(roll_c, pitch_c, k.cyh, k.syh)
    ew = qw * dw + qx * dx + qy * dy + qz * dz
    ex = qw * dx - qx * dw - qy * dz + qz * dy
    ey = qw * dy + qx * dz - qy * dw - qz * dx
    ez = qw * dz - qx * dy + qy * dx - qz * dw
    sg = 2.0 if ew >= 0.0 else -2.0  # shortest rotation
    kr, kw = k.kr, k.kw
    alx = kr[0] * sg * ex - kw[0] * p
    aly = kr[1] * sg * ey - kw[1] * q
    alz = kr[2] * sg * ez - kw[2] * r
    ixx, iyy, izz, cw = c.ixx, c.iyy, c.izz, c.cw
    mx = ixx * alx + (izz - iyy) * q * r + cw * p
    my = iyy * aly + (ixx - izz) * r * p + cw * q
    mz = izz * alz + (iyy - ixx) * p * q + cw * r

    sq, saturated = _allocate(thrust, mx, my, mz, c)
    s0, s1, s2, s3, s4, s5 = sq
    sq = [
        s0 if s0 > 0.0 else 0.0, s1 if s1 > 0.0 else 0.0, s2 if s2 > 0.0 else 0.0,
        s3 if s3 > 0.0 else 0.0, s4 if s4 > 0.0 else 0.0, s5 if s5 > 0.0 else 0.0,
    ]  # fmt: skip
    sqrt = math.sqrt
    w = [sqrt(sq[0]), sqrt(sq[1]), sqrt(sq[2]), sqrt(sq[3]), sqrt(sq[4]), sqrt(sq[5])]
    if saturated:
        # Report what the clipped rotors actually produce.
        s0, s1, s2, s3, s4, s5 = sq
        a, b, d = c.mx, c.my, c.mz
        thrust = c.kt * (s0 + s1 + s2 + s3 + s4 + s5)
        mx = a[0] * s0 + a[1] * s1 + a[2] * s2 + a[3] * s3 + a[4] * s4 + a[5] * s5
        my = b[0] * s0 + b[1] * s1 + b[2] * s2 + b[3] * s3 + b[4] * s4 + b[5] * s5
        mz = d[0] * s0 + d[1] * s1 + d[2] * s2 + d[3] * s3 + d[4] * s4 + d[5] * s5
    return (w, thrust, roll_c, pitch_c, ax, ay, az, vcx, vcy, vcz, mx, my, mz, saturated)
