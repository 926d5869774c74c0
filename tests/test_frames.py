"""Frame conversions (auvsim/plant/frames.py): round trips and known cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvsim.plant import frames

RNG = np.random.default_rng(12345)


def _random_quat() -> np.ndarray:
    q = RNG.normal(size=4)
    return q / np.linalg.norm(q)


def test_vector_round_trip_and_known_axes() -> None:
    for _ in range(20):
        v = RNG.normal(size=3)
        np.testing.assert_allclose(frames.vec_ned_to_mj(frames.vec_mj_to_ned(v)), v, atol=0)
    # MuJoCo up is NED up (= -down); MuJoCo west is NED -east; north stays north.
    np.testing.assert_allclose(frames.vec_mj_to_ned([0, 0, 1]), [0, 0, -1])
    np.testing.assert_allclose(frames.vec_mj_to_ned([0, 1, 0]), [0, -1, 0])
    np.testing.assert_allclose(frames.vec_mj_to_ned([1, 0, 0]), [1, 0, 0])


def test_depth_positive_down() -> None:
    assert frames.depth_from_mj_z(-10.0) == 10.0
    assert frames.mj_z_from_depth(3.5) == -3.5
    np.testing.assert_allclose(frames.pos_mj_to_ned([1.0, 2.0, -7.0]), [1.0, -2.0, 7.0])
    np.testing.assert_allclose(frames.pos_ned_to_mj(frames.pos_mj_to_ned([4, 5, -6])), [4, 5, -6])


def test_quaternion_round_trip_and_rotation_consistency() -> None:
    S = frames.S
    for _ in range(20):
        q = _random_quat()
        qn = frames.quat_mj_to_ned(q)
        np.testing.assert_allclose(frames.quat_ned_to_mj(qn), q, atol=1e-15)
        # R_nb = S R_WB S (module docstring), checked against an independent matrix product
        np.testing.assert_allclose(frames.rotmat_from_quat_wxyz(qn),
                                   S @ frames.rotmat_from_quat_wxyz(q) @ S, atol=1e-12)


def test_wxyz_xyzw_and_scipy_agree() -> None:
    for _ in range(10):
        q = _random_quat()
        xyzw = frames.quat_wxyz_to_xyzw(q)
        np.testing.assert_allclose(frames.quat_xyzw_to_wxyz(xyzw), q)
        np.testing.assert_allclose(Rotation.from_quat(xyzw).as_matrix(),
                                   frames.rotmat_from_quat_wxyz(q), atol=1e-12)
    # identity: w first in MuJoCo, last in scipy/Rerun
    np.testing.assert_allclose(frames.quat_wxyz_to_xyzw([1, 0, 0, 0]), [0, 0, 0, 1])


def test_euler_round_trip_and_scipy_zyx() -> None:
    for _ in range(20):
        phi, theta, psi = RNG.uniform(-3, 3), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3)
        q = frames.euler_zyx_to_quat_ned(phi, theta, psi)
        np.testing.assert_allclose(frames.quat_ned_to_euler_zyx(q), (phi, theta, psi), atol=1e-12)
        # intrinsic Z-Y-X (yaw, pitch, roll) = Fossen's R_nb = Rz Ry Rx
        R_ref = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        np.testing.assert_allclose(frames.rotmat_from_quat_wxyz(q), R_ref, atol=1e-12)


def test_pitch_nose_up_positive() -> None:
    theta = 0.3
    q_nb = frames.euler_zyx_to_quat_ned(0.0, theta, 0.0)
    nose_ned = frames.rotmat_from_quat_wxyz(q_nb) @ np.array([1.0, 0.0, 0.0])
    assert nose_ned[2] < 0.0  # nose points up = negative down component
    assert math.isclose(nose_ned[2], -math.sin(theta), rel_tol=1e-12)
    # the same attitude in MuJoCo: nose has a positive z (up) component
    q_wb = frames.quat_ned_to_mj(q_nb)
    nose_mj = frames.rotmat_from_quat_wxyz(q_wb) @ np.array([1.0, 0.0, 0.0])
    assert math.isclose(nose_mj[2], math.sin(theta), rel_tol=1e-12)
    # a rotation about MuJoCo's body +y (port) by +a is nose DOWN: theta = -a
    a = 0.2
    q_port = np.array([math.cos(a / 2), 0.0, math.sin(a / 2), 0.0])
    assert math.isclose(frames.quat_ned_to_euler_zyx(frames.quat_mj_to_ned(q_port))[1], -a,
                        rel_tol=1e-12)


def test_body_rates_sign() -> None:
    # nose-up rotation in MuJoCo is negative omega_y (port axis); FRD q must be positive
    np.testing.assert_allclose(frames.body_rates_mj_to_frd([0.0, -0.1, 0.0]), [0.0, 0.1, 0.0])
    np.testing.assert_allclose(frames.body_rates_frd_to_mj([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    # q = dtheta/dt at level flight: integrate a small body rate and read pitch back
    q_frd = 0.05
    dt = 1e-3
    omega_mj = frames.body_rates_frd_to_mj([0.0, q_frd, 0.0])
    ang = np.linalg.norm(omega_mj) * dt
    axis = omega_mj / np.linalg.norm(omega_mj)
    dq = np.r_[math.cos(ang / 2), math.sin(ang / 2) * axis]  # body-frame increment
    w1, x1, y1, z1 = 1.0, 0.0, 0.0, 0.0
    w2, x2, y2, z2 = dq
    q_new = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    theta = frames.quat_ned_to_euler_zyx(frames.quat_mj_to_ned(q_new))[1]
    assert math.isclose(theta, q_frd * dt, rel_tol=1e-9)


def test_bad_input_names_parameter() -> None:
    with pytest.raises(ValueError, match="v_mj"):
        frames.vec_mj_to_ned([1.0, 2.0])
    with pytest.raises(ValueError, match="q_wb_wxyz"):
        frames.quat_mj_to_ned([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="pitch_rad"):
        frames.euler_zyx_to_quat_ned(0.0, float("nan"), 0.0)


def test_fast_marine_state_matches_composed_conversions() -> None:
    """frames.marine_state_from_mj (plain floats) equals the composition of the functions
    above on random states and currents."""
    for _ in range(20):
        q = _random_quat()
        pos = RNG.normal(size=3)
        qvel = RNG.normal(size=6)
        c = RNG.normal(size=3)
        p_ned, q_nb, euler, uvw, pqr = frames.marine_state_from_mj(np.r_[pos, q], qvel, c)
        q_ref = frames.quat_mj_to_ned(q)
        R_nb = frames.rotmat_from_quat_wxyz(q_ref)
        np.testing.assert_allclose(p_ned, frames.pos_mj_to_ned(pos), atol=0)
        np.testing.assert_allclose(q_nb, q_ref, atol=1e-15)
        np.testing.assert_allclose(euler, frames.quat_ned_to_euler_zyx(q_ref), atol=1e-12)
        np.testing.assert_allclose(uvw, R_nb.T @ (frames.vec_mj_to_ned(qvel[:3]) - c), atol=1e-12)
        np.testing.assert_allclose(pqr, frames.body_rates_mj_to_frd(qvel[3:]), atol=0)


def test_mat6_conversion_preserves_kinetic_energy() -> None:
    M = RNG.normal(size=(6, 6))
    M = M @ M.T
    nu_mj = RNG.normal(size=6)
    nu_frd = np.r_[frames.vec_mj_to_ned(nu_mj[:3]), frames.body_rates_mj_to_frd(nu_mj[3:])]
    M_frd = frames.mat6_mj_to_frd(M)
    assert nu_frd @ M_frd @ nu_frd == pytest.approx(nu_mj @ M @ nu_mj, rel=1e-12)
