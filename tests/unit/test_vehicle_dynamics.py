"""Physics of the hexacopter model: allocation, hover, free fall, yaw torque,
rotor lag, torque-free rotation and the attitude helpers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.params import GRAVITY_MPS2, VehicleParams
from tubeavoid.vehicle import (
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

VEH = VehicleParams()
DT = 0.005


def _simulate(x: np.ndarray, u: np.ndarray, duration_s: float, veh: VehicleParams) -> np.ndarray:
    for _ in range(int(round(duration_s / DT))):
        x = rk4_step(x, u, DT, veh)
    return x


def test_layout_slices_cover_state():
    idx = np.arange(N_STATE)
    parts = np.concatenate([idx[s] for s in (POS, VEL, QUAT, OMEGA, ROTORS)])
    assert np.array_equal(parts, idx)


def test_rotor_layout_is_regular_hexagon_with_alternating_spin():
    pos, spin = rotor_layout(VEH)
    assert np.allclose(np.linalg.norm(pos, axis=1), VEH.arm_length_m)
    az = np.degrees(np.arctan2(pos[:, 1], pos[:, 0])) % 360.0
    assert np.allclose(az, 60.0 * np.arange(6))
    assert np.array_equal(spin, [1, -1, 1, -1, 1, -1])


def test_allocation_of_hover_speeds_is_weight_and_no_moment():
    a = allocation_matrix(VEH)
    assert a.shape == (4, 6)
    w_h = hover_rotor_speed(VEH)
    wrench = a @ np.full(6, w_h**2)
    assert np.allclose(wrench, [VEH.mass_kg * GRAVITY_MPS2, 0.0, 0.0, 0.0], atol=1e-12)


def test_allocation_pseudoinverse_is_right_inverse():
    assert np.allclose(allocation_matrix(VEH) @ allocation_pinv(VEH), np.eye(4), atol=1e-9)


def test_allocation_signs_follow_frd_convention():
    a = allocation_matrix(VEH)
    # Rotor 0 in front lifting pitches the nose up; rotor 1 (right-front)
    # lifting rolls left; rotor 0 spinning clockwise from above yaws the body
    # counter-clockwise (negative about body down).
    assert a[2, 0] > 0.0 and a[1, 0] == 0.0
    assert a[1, 1] < 0.0
    assert a[3, 0] == pytest.approx(-VEH.drag_torque_coeff)
    assert a[3, 1] == pytest.approx(VEH.drag_torque_coeff)


def test_hover_derivative_is_zero():
    x = hover_state(np.array([1.0, -2.0, -10.0]), math.radians(30.0), VEH)
    dx = hexacopter_derivative(0.0, x, x[ROTORS], VEH)
    assert np.allclose(dx, 0.0, atol=1e-12)


@pytest.mark.parametrize("yaw_deg", [0.0, 73.0])
def test_open_loop_hover_drifts_below_a_millimetre_in_10_s(yaw_deg):
    p0 = np.array([0.0, 0.0, -5.0])
    x0 = hover_state(p0, math.radians(yaw_deg), VEH)
    x = _simulate(x0, x0[ROTORS].copy(), 10.0, VEH)
    assert np.linalg.norm(x[POS] - p0) < 1e-3
    assert np.linalg.norm(x[VEL]) < 1e-4
    assert np.allclose(x[QUAT], x0[QUAT], atol=1e-9)


def test_free_fall_without_drag_matches_half_g_t_squared():
    veh = dataclasses.replace(VEH, linear_drag_coeff_nspm=0.0)
    x = hover_state(np.zeros(3), 0.0, veh)
    x[ROTORS] = 0.0
    t = 2.0
    x = _simulate(x, np.zeros(6), t, veh)
    # RK4 integrates a constant acceleration exactly.
    assert x[2] == pytest.approx(0.5 * GRAVITY_MPS2 * t**2, rel=1e-12)
    assert x[5] == pytest.approx(GRAVITY_MPS2 * t, rel=1e-12)
    assert np.allclose(x[0:2], 0.0) and np.allclose(x[3:5], 0.0)


def test_fall_with_linear_drag_follows_exponential_approach_to_terminal_speed():
    x = hover_state(np.zeros(3), 0.0, VEH)
    x[ROTORS] = 0.0
    t = 3.0
    x = _simulate(x, np.zeros(6), t, VEH)
    k = VEH.linear_drag_coeff_nspm / VEH.mass_kg
    v_term = GRAVITY_MPS2 / k
    v = v_term * (1.0 - math.exp(-k * t))
    z = v_term * (t - (1.0 - math.exp(-k * t)) / k)
    assert x[5] == pytest.approx(v, rel=1e-9)
    assert x[2] == pytest.approx(z, rel=1e-9)


def test_pure_yaw_torque_turns_yaw_only():
    mz = 0.05  # N m
    w = np.sqrt(allocation_pinv(VEH) @ [VEH.mass_kg * GRAVITY_MPS2, 0.0, 0.0, mz])
    assert np.allclose(allocation_matrix(VEH) @ w**2, [VEH.mass_kg * GRAVITY_MPS2, 0, 0, mz])
    x = hover_state(np.zeros(3), 0.0, VEH)
    x[ROTORS] = w
    t = 2.0
    x = _simulate(x, w, t, VEH)
    roll, pitch, yaw = euler_from_quat(x[QUAT])
    assert abs(roll) < 1e-9 and abs(pitch) < 1e-9
    assert np.linalg.norm(x[POS]) < 1e-9
    # Izz r_dot = Mz - c r: first-order approach of the yaw rate.
    izz, c = VEH.inertia_kgm2[2], VEH.angular_drag_coeff_nmsprad
    r = mz / c * (1.0 - math.exp(-c * t / izz))
    psi = mz / c * (t - izz / c * (1.0 - math.exp(-c * t / izz)))
    assert x[12] == pytest.approx(r, rel=1e-7)
    assert yaw == pytest.approx(psi, rel=1e-6)
    assert psi > 1.0  # the test turns the vehicle well over 57 degrees


def test_motor_lag_is_first_order_and_command_is_clipped():
    x = hover_state(np.zeros(3), 0.0, VEH)
    w0 = x[ROTORS].copy()
    u = np.array([w0[0] + 100.0, 2000.0, -50.0, w0[3], w0[4], w0[5]])
    n = 10
    x = _simulate(x, u, n * DT, VEH)
    tau = VEH.motor_time_constant_s
    target = np.clip(u, VEH.rotor_speed_min_radps, VEH.rotor_speed_max_radps)
    # RK4 on w_dot = (u - w) / tau multiplies the error by the degree-4
    # Taylor polynomial of exp(-dt / tau) each step.
    z = -DT / tau
    gain = (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** n
    assert np.allclose(x[ROTORS], target + (w0 - target) * gain, rtol=1e-12)
    exact = target + (w0 - target) * math.exp(-n * DT / tau)
    assert np.allclose(x[ROTORS] - target, exact - target, rtol=2e-4)


def test_torque_free_rotation_conserves_angular_momentum_and_energy():
    veh = dataclasses.replace(VEH, angular_drag_coeff_nmsprad=0.0, inertia_kgm2=(0.03, 0.05, 0.08))
    x = hover_state(np.zeros(3), 0.0, veh)
    x[ROTORS] = 0.0
    x[OMEGA] = [1.0, 0.5, 2.0]
    j = np.array(veh.inertia_kgm2)

    def momentum(s):
        return quat_to_rotmat(s[QUAT]) @ (j * s[OMEGA])

    h0, e0 = momentum(x), 0.5 * np.sum(j * x[OMEGA] ** 2)
    x1 = _simulate(x, np.zeros(6), 2.0, veh)
    assert np.allclose(momentum(x1), h0, rtol=1e-6, atol=1e-8)
    assert 0.5 * np.sum(j * x1[OMEGA] ** 2) == pytest.approx(e0, rel=1e-6)
    # The motion is not trivial: the body rates changed (intermediate axis).
    assert np.linalg.norm(x1[OMEGA] - x[OMEGA]) > 0.1


def test_front_rotor_speed_up_pitches_nose_up():
    x = hover_state(np.zeros(3), 0.0, VEH)
    x[13] += 20.0
    dx = hexacopter_derivative(0.0, x, x[ROTORS], VEH)
    assert dx[11] > 0.0 and abs(dx[10]) < 1e-12


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-3.1, 3.1),
    st.floats(-1.5, 1.5),
    st.floats(-3.1, 3.1),
)
def test_euler_quaternion_round_trip_and_rotmat(roll, pitch, yaw):
    q = quat_from_euler(roll, pitch, yaw)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert np.allclose(euler_from_quat(q), (roll, pitch, yaw), atol=1e-9)
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
        math.cos(yaw), math.sin(yaw),
    )  # fmt: skip
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    assert np.allclose(quat_to_rotmat(q), rz @ ry @ rx, atol=1e-12)
    assert tilt_angle(q) == pytest.approx(math.acos(cr * cp), abs=1e-6)


def test_rk4_keeps_quaternion_unit_and_validates_shapes():
    x = hover_state(np.zeros(3), 0.0, VEH)
    x[OMEGA] = [3.0, -2.0, 1.0]
    x = _simulate(x, x[ROTORS].copy(), 1.0, VEH)
    assert np.linalg.norm(x[QUAT]) == pytest.approx(1.0, abs=1e-14)
    with pytest.raises(ValueError):
        rk4_step(x[:18], np.zeros(6), DT, VEH)
    with pytest.raises(ValueError):
        hexacopter_derivative(0.0, x, np.zeros(5), VEH)


def _reference_derivative(x: np.ndarray, u: np.ndarray, veh: VehicleParams) -> np.ndarray:
    """The rigid-body model written independently of the kernels: rotation
    matrix, allocation matrix, quaternion product, Euler's equations (NED, SI)."""
    v, q, w_b, w = x[VEL], x[QUAT], x[OMEGA], x[ROTORS]
    a = allocation_matrix(veh)
    wrench = a @ (w * w)
    thrust, moment = wrench[0], wrench[1:]
    # Third column of R(q), in the form that is not normalised: RK4's stage
    # states carry a quaternion slightly off unit length.
    qw_, qx_, qy_, qz_ = q
    r3 = np.array([2 * (qx_ * qz_ + qw_ * qy_), 2 * (qy_ * qz_ - qw_ * qx_),
                   1 - 2 * (qx_ * qx_ + qy_ * qy_)])  # fmt: skip
    acc = (
        np.array([0.0, 0.0, GRAVITY_MPS2])
        - thrust / veh.mass_kg * r3
        - veh.linear_drag_coeff_nspm / veh.mass_kg * v
    )
    qw, qv = q[0], q[1:]
    q_dot = 0.5 * np.concatenate([[-qv @ w_b], qw * w_b + np.cross(qv, w_b)])
    j = np.array(veh.inertia_kgm2)
    w_dot = (moment - np.cross(w_b, j * w_b) - veh.angular_drag_coeff_nmsprad * w_b) / j
    u_c = np.clip(u, veh.rotor_speed_min_radps, veh.rotor_speed_max_radps)
    rotor_dot = (u_c - w) / veh.motor_time_constant_s
    return np.concatenate([v, acc, q_dot, w_dot, rotor_dot])


def _random_state(rng: np.random.Generator) -> np.ndarray:
    x = np.empty(N_STATE)
    x[POS] = rng.normal(0.0, 10.0, 3)
    x[VEL] = rng.normal(0.0, 3.0, 3)
    q = rng.normal(size=4)
    x[QUAT] = q / np.linalg.norm(q)
    x[OMEGA] = rng.normal(0.0, 2.0, 3)
    x[ROTORS] = rng.uniform(200.0, 900.0, 6)
    return x


def test_compiled_derivative_matches_an_independent_rigid_body_model():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = _random_state(rng)
        u = rng.uniform(-100.0, 1100.0, 6)  # outside the limits too: clipped
        dx = hexacopter_derivative(0.0, x, u, VEH)
        ref = _reference_derivative(x, u, VEH)
        np.testing.assert_allclose(dx, ref, rtol=1e-11, atol=1e-9)
        # For a unit quaternion that column is R's (quat_to_rotmat).
        acc_r = (GRAVITY_MPS2 * np.eye(3)[2] - VEH.linear_drag_coeff_nspm / VEH.mass_kg * x[VEL]
                 - VEH.thrust_coeff * np.sum(x[ROTORS] ** 2) / VEH.mass_kg
                 * quat_to_rotmat(x[QUAT])[:, 2])  # fmt: skip
        np.testing.assert_allclose(dx[VEL], acc_r, rtol=1e-11, atol=1e-9)


def test_compiled_rk4_is_the_classical_rk4_of_the_model():
    rng = np.random.default_rng(4)
    for _ in range(100):
        x = _random_state(rng)
        u = rng.uniform(0.0, 900.0, 6)
        k1 = _reference_derivative(x, u, VEH)
        k2 = _reference_derivative(x + 0.5 * DT * k1, u, VEH)
        k3 = _reference_derivative(x + 0.5 * DT * k2, u, VEH)
        k4 = _reference_derivative(x + DT * k3, u, VEH)
        ref = x + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        ref[QUAT] /= np.linalg.norm(ref[QUAT])
        np.testing.assert_allclose(rk4_step(x, u, DT, VEH), ref, rtol=1e-12, atol=1e-12)


def test_kernels_are_compiled_once_whatever_the_input_types():
    """Lists, integer, float32, strided and read-only inputs all reach the one
    float64 signature of each compiled kernel (a new signature costs seconds)."""
    from tubeavoid.vehicle import dynamics

    x = hover_state(np.array([1.0, 2.0, -3.0]), 0.3, VEH)
    w = np.rint(x[ROTORS])  # whole rad/s: the same value in every dtype below
    ro = x.copy()
    ro.flags.writeable = False
    strided = np.repeat(x, 2)[::2]
    ref = rk4_step(x, w, DT, VEH)
    assert not np.array_equal(ref, x)
    for xs, us in ((x.tolist(), w.tolist()), (strided, w.astype(np.float32)),
                   (ro, w.astype(int)), (x, w.astype(np.int32))):  # fmt: skip
        assert np.array_equal(rk4_step(xs, us, DT, VEH), ref)
    assert np.array_equal(rk4_step(x, w, 1, VEH), rk4_step(x, w, 1.0, VEH))  # integer step
    dx = hexacopter_derivative(0.0, x, w, VEH)
    assert np.array_equal(hexacopter_derivative(0.0, ro, w.astype(np.float32), VEH), dx)
    assert len(dynamics._rk4_kernel.signatures) == 1
    assert len(dynamics._derivative_kernel.signatures) == 1
