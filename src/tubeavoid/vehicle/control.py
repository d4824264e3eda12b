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

The controller is a pure function of the state and the desired position; it
runs as a numba kernel (``cache=True``, no fastmath) whose operation order is
that of the float code it replaced, so its commands are the same bit for bit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from tubeavoid.params import GRAVITY_MPS2, ControllerParams, VehicleParams
from tubeavoid.vehicle.dynamics import (
    _V_M,
    _V_MX,
    _V_MY,
    _V_MZ,
    _V_PINV,
    _V_WMAX,
    _V_WMIN,
    _consts,
    _f64,
    _quat_from_roll_pitch,
)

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
    """Per-ControllerParams constants; ``arr`` is the float64 array the
    controller kernel reads (layout in the ``_K_*`` indices below)."""

    __slots__ = ("params", "vmax", "kp", "kv", "tan_tilt", "tilt", "azmax", "kr", "kw", "yaw",
                 "ab", "v_lin", "d_off",
                 "cy", "sy", "cyh", "syh", "arr")  # fmt: skip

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
        arr = np.array(
            (self.kp, self.v_lin, self.ab, self.d_off, self.vmax, self.kv, self.azmax,
             self.tan_tilt, self.cy, self.sy, self.tilt, self.cyh, self.syh,
             *self.kr, *self.kw, self.yaw),
            dtype=np.float64,
        )  # fmt: skip
        arr.flags.writeable = False
        self.arr = arr


# Layout of _CtrlConsts.arr: kp, v_lin, a_b, d_off, v_max, kv, az_max,
# tan(max tilt), cos/sin(yaw), max tilt, cos/sin(yaw / 2), the attitude gains
# (3), the rate gains (3), yaw.
_K_KP, _K_VLIN, _K_AB, _K_DOFF, _K_VMAX, _K_KV, _K_AZMAX, _K_TAN = 0, 1, 2, 3, 4, 5, 6, 7
_K_CY, _K_SY, _K_TILT, _K_CYH, _K_SYH, _K_KR, _K_KW, _K_YAW = 8, 9, 10, 11, 12, 13, 16, 19

# Layout of the controller kernel's output: rotor speeds (6), thrust, roll and
# pitch commands, acceleration (3), velocity (3) and moment (3) commands, the
# saturation flag (1.0 / 0.0).
_O_W, _O_THRUST, _O_ROLL, _O_PITCH, _O_ACC, _O_VEL, _O_MOM, _O_SAT = 0, 6, 7, 8, 9, 12, 15, 18
_O_LEN = 19


@functools.lru_cache(maxsize=64)
def _ctrl_consts(p: ControllerParams) -> _CtrlConsts:
    """The controller kernel's constants of ``p``, built once per distinct value."""
    return _CtrlConsts(p)


@njit(cache=True)
def _lo_hi(v: np.ndarray) -> tuple[float, float]:
    """``(min(v), max(v))`` of 6 values as Python's ``min`` and ``max`` take
    them (the first kept unless a later one is smaller, resp. larger)."""
    lo = hi = v[0]
    for i in range(1, 6):
        if v[i] < lo:
            lo = v[i]
        if v[i] > hi:
            hi = v[i]
    return lo, hi


@njit(cache=True)
def _allocate(
    thrust: float, mx: float, my: float, mz: float, c: np.ndarray, sq: np.ndarray
) -> bool:
    """Squared rotor speeds for (T, M) into ``sq`` (6,); moments before thrust,
    yaw last. Returns whether a rotor limit changed the thrust or the moments."""
    lo, hi = c[_V_WMIN] * c[_V_WMIN], c[_V_WMAX] * c[_V_WMAX]
    mom = np.empty(6)
    for i in range(6):
        j = _V_PINV + 4 * i
        mom[i] = c[j + 1] * mx + c[j + 2] * my + c[j + 3] * mz
    m_lo, m_hi = _lo_hi(mom)
    saturated = False
    room = hi - lo
    if m_hi - m_lo > room:
        saturated = True
        rp, yw, trial = np.empty(6), np.empty(6), np.empty(6)
        for i in range(6):
            j = _V_PINV + 4 * i
            rp[i] = c[j + 1] * mx + c[j + 2] * my
            yw[i] = c[j + 3] * mz
        rp_lo, rp_hi = _lo_hi(rp)
        if rp_hi - rp_lo >= room:
            # Even roll/pitch alone do not fit: scale them, drop yaw.
            s = room / (rp_hi - rp_lo)
            for i in range(6):
                mom[i] = s * rp[i]
        else:
            # The spread is convex in the yaw scale: bisect for the largest fit.
            s_lo, s_hi = 0.0, 1.0
            for _ in range(12):
                s = 0.5 * (s_lo + s_hi)
                for i in range(6):
                    trial[i] = rp[i] + s * yw[i]
                t_lo, t_hi = _lo_hi(trial)
                if t_hi - t_lo <= room:
                    s_lo = s
                else:
                    s_hi = s
            for i in range(6):
                mom[i] = rp[i] + s_lo * yw[i]
        m_lo, m_hi = _lo_hi(mom)
    # A common shift of the squared speeds changes the thrust only (the moment
    # columns of the inverse sum to zero for the symmetric hexagon).
    col = thrust / (6.0 * c[0])
    c_lo, c_hi = lo - m_lo, hi - m_hi
    if col < c_lo:
        col, saturated = c_lo, True
    elif col > c_hi:
        col, saturated = c_hi, True
    for i in range(6):
        sq[i] = col + mom[i]
    return saturated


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
    xa = _f64(x)
    if isinstance(desired_position, np.ndarray):
        xd, yd, zd = desired_position.tolist()
    else:
        xd, yd, zd = (float(v) for v in desired_position)
    if xa.shape != (19,):
        raise ValueError(f"state must have 19 elements, got shape {xa.shape}")
    if not (math.isfinite(xd) and math.isfinite(yd) and math.isfinite(zd)):
        raise ValueError(f"desired position must be finite, got {(xd, yd, zd)}")
    out = np.empty(_O_LEN)
    _control(xa, float(xd), float(yd), float(zd), c.arr, k.arr, out)
    return ControlCommand(
        rotor_speed_cmd=out[_O_W : _O_W + 6],
        thrust_n=float(out[_O_THRUST]),
        attitude_cmd=np.array((out[_O_ROLL], out[_O_PITCH], k.yaw)),
        accel_cmd=out[_O_ACC : _O_ACC + 3],
        velocity_cmd=out[_O_VEL : _O_VEL + 3],
        moment_cmd_nm=out[_O_MOM : _O_MOM + 3],
        saturated=bool(out[_O_SAT]),
    )


@njit(cache=True)
def _control(
    x: np.ndarray, xd: float, yd: float, zd: float, c: np.ndarray, k: np.ndarray,
    out: np.ndarray,
) -> None:
    """The controller kernel (validated inputs): state ``x`` (19,), setpoint
    (xd, yd, zd) NED m, vehicle and controller constants ``c``, ``k``; writes
    the command into ``out`` (layout ``_O_*``). Compiled, no fastmath: the
    operation order is that of the float code it replaced, bit for bit.
    """
    px, py, pz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
    qw, qx, qy, qz, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11], x[12]

    # Outer loop: velocity command saturated at cruise speed.
    kp, vmax = k[_K_KP], k[_K_VMAX]
    vcx, vcy, vcz = kp * (xd - px), kp * (yd - py), kp * (zd - pz)
    vn = math.sqrt(vcx * vcx + vcy * vcy + vcz * vcz)
    if vn > k[_K_VLIN]:
        # Beyond the linear zone the speed is the one that can still stop at
        # the setpoint braking at a_b (ArduPilot's sqrt_controller).
        target = math.sqrt(2.0 * k[_K_AB] * (vn / kp - k[_K_DOFF]))
        s = (vmax if vmax < target else target) / vn  # Python's min(target, vmax)
        vcx, vcy, vcz = vcx * s, vcy * s, vcz * s
    elif vn > vmax:
        s = vmax / vn
        vcx, vcy, vcz = vcx * s, vcy * s, vcz * s
    kv, cd = k[_K_KV], c[2]
    ax = kv * (vcx - vx) + cd * vcx
    ay = kv * (vcy - vy) + cd * vcy
    az = kv * (vcz - vz) + cd * vcz
    azmax = k[_K_AZMAX]
    az = -azmax if az < -azmax else azmax if az > azmax else az
    # Tilt cone: horizontal specific force at most (g - az) tan(max_tilt).
    up = GRAVITY_MPS2 - az
    ah = math.sqrt(ax * ax + ay * ay)
    ahmax = up * k[_K_TAN]
    if ah > ahmax:
        s = ahmax / ah
        ax, ay = ax * s, ay * s

    # Thrust along body -z equal to m (a - g e3); Euler angles from its direction.
    thrust = c[_V_M] * math.sqrt(ax * ax + ay * ay + up * up)
    cy, sy = k[_K_CY], k[_K_SY]
    axh = cy * ax + sy * ay
    ayh = -sy * ax + cy * ay
    pitch_c = math.atan2(-axh, up)
    roll_c = math.atan2(ayh, math.sqrt(axh * axh + up * up))
    tl = k[_K_TILT]
    pitch_c = -tl if pitch_c < -tl else tl if pitch_c > tl else pitch_c
    roll_c = -tl if roll_c < -tl else tl if roll_c > tl else roll_c

    # Attitude error q_e = conj(q) (x) q_d, in body axes.
    dw, dx, dy, dz = _quat_from_roll_pitch(roll_c, pitch_c, k[_K_CYH], k[_K_SYH])
    ew = qw * dw + qx * dx + qy * dy + qz * dz
    ex = qw * dx - qx * dw - qy * dz + qz * dy
    ey = qw * dy + qx * dz - qy * dw - qz * dx
    ez = qw * dz - qx * dy + qy * dx - qz * dw
    sg = 2.0 if ew >= 0.0 else -2.0  # shortest rotation
    kr, kw = _K_KR, _K_KW
    alx = k[kr] * sg * ex - k[kw] * p
    aly = k[kr + 1] * sg * ey - k[kw + 1] * q
    alz = k[kr + 2] * sg * ez - k[kw + 2] * r
    ixx, iyy, izz, cw = c[3], c[4], c[5], c[9]
    mx = ixx * alx + (izz - iyy) * q * r + cw * p
    my = iyy * aly + (ixx - izz) * r * p + cw * q
    mz = izz * alz + (iyy - ixx) * p * q + cw * r

    sq = np.empty(6)
    saturated = _allocate(thrust, mx, my, mz, c, sq)
    for i in range(6):
        sq[i] = sq[i] if sq[i] > 0.0 else 0.0
        out[_O_W + i] = math.sqrt(sq[i])
    if saturated:
        # Report what the clipped rotors actually produce.
        s0, s1, s2, s3, s4, s5 = sq[0], sq[1], sq[2], sq[3], sq[4], sq[5]
        a, b, d = _V_MX, _V_MY, _V_MZ
        thrust = c[0] * (s0 + s1 + s2 + s3 + s4 + s5)
        mx = (c[a] * s0 + c[a + 1] * s1 + c[a + 2] * s2 + c[a + 3] * s3 + c[a + 4] * s4
              + c[a + 5] * s5)  # fmt: skip
        my = (c[b] * s0 + c[b + 1] * s1 + c[b + 2] * s2 + c[b + 3] * s3 + c[b + 4] * s4
              + c[b + 5] * s5)  # fmt: skip
        mz = (c[d] * s0 + c[d + 1] * s1 + c[d + 2] * s2 + c[d + 3] * s3 + c[d + 4] * s4
              + c[d + 5] * s5)  # fmt: skip
    out[_O_THRUST], out[_O_ROLL], out[_O_PITCH] = thrust, roll_c, pitch_c
    out[_O_ACC], out[_O_ACC + 1], out[_O_ACC + 2] = ax, ay, az
    out[_O_VEL], out[_O_VEL + 1], out[_O_VEL + 2] = vcx, vcy, vcz
    out[_O_MOM], out[_O_MOM + 1], out[_O_MOM + 2] = mx, my, mz
    out[_O_SAT] = 1.0 if saturated else 0.0
