"""Closed-loop behaviour of the cascaded position controller on the
hexacopter model: hover hold, position step, cruise at a far goal, the 30 m
obstacle-free flight of Simulation I, the tilt limit and rotor saturation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tubeavoid.params import GRAVITY_MPS2, ControllerParams, VehicleParams
from tubeavoid.vehicle import (
    POS,
    QUAT,
    VEL,
    euler_from_quat,
    hover_rotor_speed,
    hover_state,
    position_control,
    quat_from_euler,
    rk4_step,
    tilt_angle,
)

VEH = VehicleParams()
CTRL = ControllerParams()
DT = 0.005


def _fly(x, goal, duration_s, ctrl=CTRL, veh=VEH):
    """Closed-loop flight; returns times (s), states (n, 19), commands."""
    n = int(round(duration_s / DT))
    xs, cmds = np.empty((n, x.size)), []
    for k in range(n):
        cmd = position_control(x, goal, ctrl, veh)
        x = rk4_step(x, cmd.rotor_speed_cmd, DT, veh)
        xs[k] = x
        cmds.append(cmd)
    return DT * np.arange(1, n + 1), xs, cmds


def test_hover_hold_commands_hover_speeds_and_is_pure():
    x = hover_state(np.array([3.0, 4.0, -5.0]), 0.0, VEH)
    x_copy = x.copy()
    cmd = position_control(x, x[POS].copy(), CTRL, VEH)
    assert np.allclose(cmd.rotor_speed_cmd, hover_rotor_speed(VEH), rtol=1e-12)
    assert cmd.thrust_n == pytest.approx(VEH.mass_kg * GRAVITY_MPS2)
    assert np.allclose(cmd.attitude_cmd, 0.0) and np.allclose(cmd.accel_cmd, 0.0)
    assert not cmd.saturated
    assert np.array_equal(x, x_copy)
    again = position_control(x, x[POS].copy(), CTRL, VEH)
    assert np.array_equal(again.rotor_speed_cmd, cmd.rotor_speed_cmd)


def test_position_step_settles_without_steady_state_error():
    goal = np.array([2.0, 1.0, -1.0])
    t, xs, _ = _fly(hover_state(np.zeros(3), 0.0, VEH), goal, 10.0)
    # the brief's settling figure is 2 cm; with no disturbance the loop has no
    # steady-state error at all (measured 8.6e-7 m at 10 s), so hold it to 1 mm
    assert np.linalg.norm(xs[-1, POS] - goal) < 1e-3
    assert np.linalg.norm(xs[-1, VEL]) < 1e-3
    # It is a real transient: 1 s in, the vehicle is still well short of it.
    assert np.linalg.norm(xs[int(1.0 / DT) - 1, POS] - goal) > 0.5


def test_far_goal_tilt_command_limited_and_speed_settles_at_cruise():
    goal = np.array([100.0, 0.0, 0.0])
    t, xs, cmds = _fly(hover_state(np.zeros(3), 0.0, VEH), goal, 20.0)
    att = np.array([c.attitude_cmd for c in cmds])
    limit = math.radians(CTRL.max_tilt_deg)
    assert np.max(np.abs(att[:, :2])) <= limit + 1e-12
    # The limit is actually reached while accelerating.
    assert np.max(np.abs(att[:, 1])) == pytest.approx(limit)
    speed = np.linalg.norm(xs[:, VEL], axis=1)
    window = (t >= 5.0) & (t <= 20.0)
    assert np.all(np.abs(speed[window] / CTRL.cruise_speed_mps - 1.0) < 0.05)
    assert np.mean(speed[window]) == pytest.approx(CTRL.cruise_speed_mps, rel=0.01)


def test_diagonal_far_goal_limits_roll_and_pitch_and_total_tilt():
    goal = np.array([60.0, -60.0, -30.0])
    t, xs, cmds = _fly(hover_state(np.zeros(3), 0.0, VEH), goal, 12.0)
    att = np.array([c.attitude_cmd for c in cmds])
    limit = math.radians(CTRL.max_tilt_deg)
    assert np.max(np.abs(att[:, :2])) <= limit + 1e-12
    tilt_cmd = np.arccos(np.cos(att[:, 0]) * np.cos(att[:, 1]))
    assert np.max(tilt_cmd) <= limit + 1e-9
    # Both axes work: the goal lies between north and west.
    assert np.max(np.abs(att[:, 0])) > math.radians(5.0)
    assert np.max(np.abs(att[:, 1])) > math.radians(5.0)
    speed = np.linalg.norm(xs[:, VEL], axis=1)
    assert speed[-1] == pytest.approx(CTRL.cruise_speed_mps, rel=0.05)


def _arrival(ctrl):
    goal = np.array([30.0, 0.0, 0.0])
    t, xs, _ = _fly(hover_state(np.zeros(3), math.radians(ctrl.yaw_deg), VEH), goal, 13.0, ctrl)
    dist = np.linalg.norm(xs[:, POS] - goal, axis=1)
    reached = np.flatnonzero(dist < 0.5)
    tilt = np.array([tilt_angle(q) for q in xs[:, QUAT]])
    return (t[reached[0]] if reached.size else math.inf), xs, tilt


def test_obstacle_free_30_m_flight_arrives_near_cruise_time_within_tilt():
    """30 m at cruise speed, minus what the tilt limit must lose: accelerating
    from rest at most at g tan(20 deg) costs at least v / (2 a) against flying
    at cruise all along; acceleration and braking together cost at most 1.5 s."""
    t_arr, xs, tilt = _arrival(CTRL)
    print(f"obstacle-free 30 m arrival: {t_arr:.3f} s")
    a_tilt = 9.80665 * math.tan(math.radians(CTRL.max_tilt_deg))
    cruise_time = 30.0 / CTRL.cruise_speed_mps
    assert cruise_time + CTRL.cruise_speed_mps / (2.0 * a_tilt) <= t_arr <= cruise_time + 1.5
    assert math.degrees(np.max(tilt)) <= 20.5
    # Altitude held and no lateral motion on the way.
    assert np.max(np.abs(xs[:, 2])) < 0.1
    assert np.max(np.abs(xs[:, 1])) < 1e-3


def test_yaw_is_held_and_does_not_change_the_flight():
    ctrl45 = dataclasses.replace(CTRL, yaw_deg=45.0)
    t0, _, _ = _arrival(CTRL)
    t45, xs, tilt = _arrival(ctrl45)
    assert t45 == pytest.approx(t0, abs=0.011)
    yaws = np.array([euler_from_quat(q)[2] for q in xs[:, QUAT]])
    # Roll and pitch transients couple into yaw a little; the soft yaw loop
    # removes it.
    assert np.max(np.abs(yaws - math.radians(45.0))) < math.radians(1.0)
    assert abs(yaws[-1] - math.radians(45.0)) < 1e-4
    assert math.degrees(np.max(tilt)) <= 20.5


def test_yaw_error_is_removed():
    x = hover_state(np.zeros(3), math.radians(30.0), VEH)
    _, xs, _ = _fly(x, np.zeros(3), 4.0)
    roll, pitch, yaw = euler_from_quat(xs[-1, QUAT])
    assert abs(yaw - math.radians(CTRL.yaw_deg)) < 1e-3
    assert np.linalg.norm(xs[-1, POS]) < 1e-3


def _tilted_state(roll_deg, yaw_rate=0.0):
    x = hover_state(np.zeros(3), 0.0, VEH)
    x[QUAT] = quat_from_euler(math.radians(roll_deg), 0.0, 0.0)
    x[12] = yaw_rate
    return x


def _roll_moment(roll_deg):
    # Level command, zero rates: quaternion error of a pure roll.
    return (
        -VEH.inertia_kgm2[0]
        * CTRL.attitude_gain_per_s2[0]
        * 2.0
        * math.sin(math.radians(roll_deg) / 2.0)
    )


def _roll_for_moment_of(roll_deg_at_100: float) -> float:
    """Roll error (deg) whose PD roll moment equals that of ``roll_deg_at_100``
    under a roll gain of 100 1/s^2 (the cases were built for that gain)."""
    k = CTRL.attitude_gain_per_s2[0]
    return math.degrees(2.0 * math.asin(100.0 / k * math.sin(math.radians(roll_deg_at_100) / 2)))


def test_saturation_keeps_moments_and_gives_up_thrust():
    roll = _roll_for_moment_of(80.0)
    x = _tilted_state(roll)
    climb = np.array([0.0, 0.0, -100.0])  # climb command: large thrust demand
    cmd = position_control(x, climb, CTRL, VEH)
    wanted_thrust = VEH.mass_kg * (GRAVITY_MPS2 + CTRL.max_vertical_accel_mps2)
    assert cmd.saturated
    assert cmd.moment_cmd_nm[0] == pytest.approx(_roll_moment(roll), rel=1e-9)
    assert abs(_roll_moment(roll)) > 3.8  # the moment of the 80-degree case at gain 100
    assert cmd.thrust_n < wanted_thrust - 1.0
    assert np.max(cmd.rotor_speed_cmd) == pytest.approx(VEH.rotor_speed_max_radps)
    assert np.min(cmd.rotor_speed_cmd) >= VEH.rotor_speed_min_radps


def test_saturation_reduces_yaw_before_roll():
    roll = _roll_for_moment_of(70.0)
    x = _tilted_state(roll, yaw_rate=3.0)
    cmd = position_control(x, np.zeros(3), CTRL, VEH)
    izz = VEH.inertia_kgm2[2]
    wanted_mz = -izz * CTRL.rate_gain_per_s[2] * 3.0 + VEH.angular_drag_coeff_nmsprad * 3.0
    assert cmd.saturated
    assert cmd.moment_cmd_nm[0] == pytest.approx(_roll_moment(roll), rel=1e-9)
    assert wanted_mz < cmd.moment_cmd_nm[2] < 0.0
    assert np.all(cmd.rotor_speed_cmd <= VEH.rotor_speed_max_radps + 1e-9)
    assert np.all(cmd.rotor_speed_cmd >= VEH.rotor_speed_min_radps)


def test_unreachable_roll_moment_is_scaled_to_the_rotor_limits():
    x = _tilted_state(179.0)
    cmd = position_control(x, np.zeros(3), CTRL, VEH)
    # Largest roll moment: the two right rotors at the limit, the left at zero.
    arm_y = VEH.arm_length_m * math.sin(math.radians(60.0))
    mx_max = 2.0 * VEH.thrust_coeff * arm_y * VEH.rotor_speed_max_radps**2
    assert cmd.saturated
    assert cmd.moment_cmd_nm[0] == pytest.approx(-mx_max, rel=1e-9)
    assert abs(_roll_moment(179.0)) > mx_max
    assert np.all(cmd.rotor_speed_cmd <= VEH.rotor_speed_max_radps + 1e-9)
    assert np.all(cmd.rotor_speed_cmd >= 0.0)
    # Rotors 1 and 2 are the right-hand ones (y > 0).
    assert np.allclose(cmd.rotor_speed_cmd[[1, 2]], VEH.rotor_speed_max_radps)
    # (sqrt of a rounding-level squared speed: atol in rad/s)
    assert np.allclose(cmd.rotor_speed_cmd[[4, 5]], VEH.rotor_speed_min_radps, atol=1e-3)


def test_bad_inputs_are_rejected():
    x = hover_state(np.zeros(3), 0.0, VEH)
    with pytest.raises(ValueError):
        position_control(x, np.array([np.nan, 0.0, 0.0]), CTRL, VEH)
    with pytest.raises(ValueError):
        position_control(x[:13], np.zeros(3), CTRL, VEH)


def test_outer_loop_and_thrust_numbers_in_the_linear_zone():
    """5 cm north of a level hover: velocity command kp e, acceleration
    kv (v_c - v) + (c_d / m) v_c, pitch atan2(-a_x, g), thrust m |a - g e3|,
    the pitch moment of the attitude PD (computed here, not by the kernel)."""
    x = hover_state(np.zeros(3), 0.0, VEH)
    cmd = position_control(x, np.array([0.05, 0.0, 0.0]), CTRL, VEH)
    vc = CTRL.position_gain_per_s * 0.05
    ax = CTRL.velocity_gain_per_s * vc + VEH.linear_drag_coeff_nspm / VEH.mass_kg * vc
    pitch = math.atan2(-ax, GRAVITY_MPS2)
    np.testing.assert_allclose(cmd.velocity_cmd, [vc, 0.0, 0.0], rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(cmd.accel_cmd, [ax, 0.0, 0.0], rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(cmd.attitude_cmd, [0.0, pitch, 0.0], rtol=1e-15, atol=1e-300)
    assert not cmd.saturated
    assert cmd.thrust_n == pytest.approx(VEH.mass_kg * math.hypot(ax, GRAVITY_MPS2), rel=1e-12)
    # q_e = conj(level) (x) q_d(pitch): its y part is sin(pitch / 2); no rates.
    my = VEH.inertia_kgm2[1] * CTRL.attitude_gain_per_s2[1] * 2.0 * math.sin(0.5 * pitch)
    assert cmd.moment_cmd_nm[1] == pytest.approx(my, rel=1e-12)
    assert abs(cmd.moment_cmd_nm[0]) < 1e-15 and abs(cmd.moment_cmd_nm[2]) < 1e-15
    # The rotor command produces exactly that thrust and moment.
    from tubeavoid.vehicle import allocation_matrix

    wrench = allocation_matrix(VEH) @ cmd.rotor_speed_cmd**2
    np.testing.assert_allclose(wrench[:3], [cmd.thrust_n, 0.0, my], rtol=1e-9, atol=1e-12)


def test_tilt_limit_holds_for_random_states_and_setpoints():
    """The commanded specific force tilts at most max_tilt_deg from vertical and
    the roll and pitch commands stay within it, over 500 random cases."""
    rng = np.random.default_rng(11)
    tilt = math.radians(CTRL.max_tilt_deg)
    worst = 0.0
    for _ in range(500):
        x = hover_state(rng.normal(0.0, 5.0, 3), 0.0, VEH)
        x[VEL] = rng.normal(0.0, 4.0, 3)
        cmd = position_control(x, x[POS] + rng.normal(0.0, 50.0, 3), CTRL, VEH)
        ax, ay, az = cmd.accel_cmd
        angle = math.atan2(math.hypot(ax, ay), GRAVITY_MPS2 - az)
        worst = max(worst, angle)
        assert angle <= tilt + 1e-12
        assert abs(cmd.attitude_cmd[0]) <= tilt and abs(cmd.attitude_cmd[1]) <= tilt
        assert abs(az) <= CTRL.max_vertical_accel_mps2
    assert worst > tilt - 1e-9  # the limit is reached, not only respected


def test_advance_is_the_public_controller_then_rk4_bit_for_bit():
    from tubeavoid.vehicle import Hexacopter

    rng = np.random.default_rng(5)
    ctrl = dataclasses.replace(CTRL, yaw_deg=25.0)
    hexa = Hexacopter(VEH, ctrl)
    for _ in range(300):
        x = hover_state(rng.normal(0.0, 5.0, 3), math.radians(25.0), VEH)
        x[VEL] = rng.normal(0.0, 2.0, 3)
        x[10:13] = rng.normal(0.0, 1.0, 3)
        d = x[POS] + rng.normal(0.0, 10.0, 3)
        cmd = position_control(x, d, ctrl, VEH)
        tick = hexa.advance(x.tolist(), tuple(d.tolist()), DT)
        assert isinstance(tick.state, list) and len(tick.state) == 19
        assert np.array_equal(tick.state, rk4_step(x, cmd.rotor_speed_cmd, DT, VEH))
        assert tick.attitude_cmd == tuple(cmd.attitude_cmd.tolist())


def test_advance_rejects_a_state_of_the_wrong_length():
    from tubeavoid.vehicle import Hexacopter

    hexa = Hexacopter(VEH, CTRL)
    x = hexa.hover_state(np.zeros(3)).tolist()
    with pytest.raises(ValueError, match="19 elements"):
        hexa.advance(x[:13], (1.0, 0.0, 0.0), DT)


def test_closed_loop_hover_is_an_equilibrium():
    from tubeavoid.vehicle import Hexacopter

    hexa = Hexacopter(VEH, CTRL)
    p0 = np.array([1.0, -2.0, -7.0])
    x = hexa.hover_state(p0).tolist()
    for _ in range(2000):  # 10 s
        x = hexa.advance(x, tuple(p0.tolist()), DT).state
    x = np.array(x)
    assert np.linalg.norm(x[POS] - p0) < 1e-9 and np.linalg.norm(x[VEL]) < 1e-9
    np.testing.assert_allclose(x[13:19], hover_rotor_speed(VEH), rtol=1e-12)


def test_advance_block_is_repeated_advance_and_stops_at_the_first_event():
    """The loop's compiled block: n ticks of advance bit for bit, the sphere
    and goal tests of ticks 1 .. n-1, stopping at the first."""
    from tubeavoid.vehicle import Hexacopter

    hexa = Hexacopter(VEH, CTRL)
    x0 = hexa.hover_state(np.zeros(3))
    x0[VEL] = [3.0, 0.0, 0.0]
    goal = np.array([30.0, 0.0, 0.0])
    n = 40
    ref, att = [x0], []
    for _ in range(n):
        tick = hexa.advance(ref[-1].tolist(), (30.0, 0.0, 0.0), DT)
        ref.append(np.array(tick.state))
        att.append(tick.attitude_cmd)
    ref = np.array(ref)
    # A sphere far away: no event, every tick flown.
    far = np.tile([[500.0, 0.0, 0.0]], (n - 1, 1, 1))
    radii = np.array([1.0])
    st, at, stop, event = hexa._advance_block(x0, (30.0, 0.0, 0.0), DT, n, far, radii,
                                              0.4, goal, 0.5, False)  # fmt: skip
    assert (stop, event) == (n, 0)
    assert np.array_equal(st, ref[1:]) and np.array_equal(at, np.array(att))
    # A sphere whose surface the vehicle reaches between ticks 17 and 18: the
    # first tick with separation < 0.4 m is the event.
    centre = ref[18, 0:3] + [0.4 + 1.0 - 1e-6, 0.0, 0.0]
    near = np.tile(centre, (n - 1, 1, 1))
    sep = np.linalg.norm(ref[1:n, 0:3] - centre, axis=1) - 1.0
    first = int(np.argmax(sep < 0.4)) + 1
    assert first == 18
    st, at, stop, event = hexa._advance_block(x0, (30.0, 0.0, 0.0), DT, n, near, radii,
                                              0.4, goal, 0.5, False)  # fmt: skip
    assert (stop, event) == (first, 1)
    assert np.array_equal(st[:first], ref[1 : first + 1])
    # A goal within tolerance from tick 25 on; the sphere removed.
    g = ref[25, 0:3] + [0.5 - 1e-9, 0.0, 0.0]
    st, at, stop, event = hexa._advance_block(x0, (30.0, 0.0, 0.0), DT, n, far[:, :0],
                                              radii[:0], 0.4, g, 0.5, False)  # fmt: skip
    assert np.linalg.norm(ref[24, 0:3] - g) > 0.5
    assert (stop, event) == (25, 2)
