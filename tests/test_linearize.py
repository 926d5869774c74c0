"""Linearisation of the vehicle (auvsim.plant.linearize): exact round trips, an independent
rigid-plane reference, kinematic structure, and the vehicle's own small-amplitude response."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy import linalg, signal

from auvsim.plant.linearize import (
    continuous_from_discrete,
    continuous_jacobians,
    linearize_vehicle,
    prescribe_joint,
)
from auvsim.plant.vehicle import Vehicle, VehicleVariant

SPEED, DEPTH = 5.0, 20.0


# ------------------------------------------------------------------ pure linear algebra
def test_continuous_from_discrete_inverts_zoh() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6)) - 3.0 * np.eye(6)
    B = rng.normal(size=(6, 2))
    dt = 0.01
    aug = np.zeros((8, 8))
    aug[:6, :6], aug[:6, 6:] = A * dt, B * dt
    E = linalg.expm(aug)
    A2, B2 = continuous_from_discrete(E[:6, :6], E[:6, 6:], dt)
    np.testing.assert_allclose(A2, A, atol=1e-9)
    np.testing.assert_allclose(B2, B, atol=1e-9)


def test_continuous_from_discrete_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="dt"):
        continuous_from_discrete(np.eye(2), np.ones((2, 1)), 0.0)
    with pytest.raises(ValueError, match="Ad"):
        continuous_from_discrete(np.ones((2, 3)), np.ones((2, 1)), 0.1)
    with pytest.raises(ValueError, match="Ad"):  # eigenvalue -1: no real logarithm
        continuous_from_discrete(-np.eye(2), np.ones((2, 1)), 0.1)


def test_prescribe_joint_is_the_constrained_mechanical_system() -> None:
    """M a + C v + K q = e_h tau: holding joint h gives M_bb a_b = -K_bb q_b - C_bb v_b - K_bh h."""
    rng = np.random.default_rng(7)
    n = 4
    L = rng.normal(size=(n, n))
    M = L @ L.T + n * np.eye(n)
    K = rng.normal(size=(n, n))
    C = rng.normal(size=(n, n))
    h = 2
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    drive = np.concatenate([np.zeros(n), Minv[:, h] * 5.0])  # the servo torque's column
    A_r, b_r, keep = prescribe_joint(A, drive, pos_index=h, vel_index=n + h)
    b_idx = [i for i in range(n) if i != h]
    Mbb = M[np.ix_(b_idx, b_idx)]
    ref = np.block([[np.zeros((n - 1, n - 1)), np.eye(n - 1)],
                    [-np.linalg.solve(Mbb, K[np.ix_(b_idx, b_idx)]),
                     -np.linalg.solve(Mbb, C[np.ix_(b_idx, b_idx)])]])
    ref_b = np.concatenate([np.zeros(n - 1), -np.linalg.solve(Mbb, K[b_idx, h])])
    assert list(keep) == b_idx + [n + i for i in b_idx]
    np.testing.assert_allclose(A_r, ref, atol=1e-10)
    np.testing.assert_allclose(b_r, ref_b, atol=1e-10)
    with pytest.raises(ValueError, match="drive"):
        prescribe_joint(A, np.zeros(2 * n), pos_index=h, vel_index=n + h)


# ------------------------------------------------------------------ MuJoCo toy: hinged vs welded flap
def _toy_xml(hinged: bool, delta0: float) -> str:
    joint = '<joint name="hinge" type="hinge" axis="0 1 0" damping="0.5"/>' if hinged else ""
    quat = "1 0 0 0" if hinged else f"{np.cos(delta0 / 2)} 0 {np.sin(delta0 / 2)} 0"
    act = ('<actuator><position name="servo" joint="hinge" kp="400" kv="5" timeconst="0.05"/>'
           '</actuator>') if hinged else ""
    return f"""<mujoco><option density="1025" gravity="0 0 0" timestep="0.002" integrator="implicitfast"/>
<worldbody><body name="hull"><freejoint/><inertial pos="0.05 0 0" mass="60" diaginertia="1 15 15"/>
<geom type="ellipsoid" size="1.0 0.12 0.12" fluidshape="ellipsoid" fluidcoef="0.5 0.25 1.5 0.02 1"
 contype="0" conaffinity="0"/>
<body name="flap" pos="-0.9 0 0" quat="{quat}"><inertial pos="-0.05 0 0" mass="0.5" diaginertia="0.001 0.002 0.002"/>
{joint}<geom type="ellipsoid" size="0.06 0.2 0.008" pos="-0.05 0 0" fluidshape="ellipsoid"
 fluidcoef="0.5 0.25 1.5 0.5 1" contype="0" conaffinity="0"/></body>
</body></worldbody>{act}</mujoco>"""


def test_hinge_as_input_equals_a_welded_plane() -> None:
    """Prescribing the hinge (servo eliminated) reproduces, to round-off, a model whose flap is
    welded at the same angle, and its input column is d(acceleration)/d(weld angle)."""
    U, d0 = 3.0, 0.05
    m = mujoco.MjModel.from_xml_string(_toy_xml(True, d0))
    d = mujoco.MjData(m)
    d.qvel[0] = U
    d.qpos[7] = d0
    # hold the hinge in equilibrium: servo setpoint = angle + droop
    d.ctrl[0] = d0
    for _ in range(6):
        d.act[0] = d.ctrl[0]
        mujoco.mj_forward(m, d)
        a0 = d.qacc[6]
        d.act[0] += 1e-6
        mujoco.mj_forward(m, d)
        d.ctrl[0] -= a0 / ((d.qacc[6] - a0) / 1e-6)
    d.act[0] = d.ctrl[0]
    mujoco.mj_forward(m, d)
    nv = m.nv
    Ac, _ = continuous_jacobians(m, d)
    A_r, b_r, _ = prescribe_joint(Ac, Ac[:, 2 * nv], 6, nv + 6, drop=[2 * nv])

    def welded(delta: float):
        mw = mujoco.MjModel.from_xml_string(_toy_xml(False, delta))
        dw = mujoco.MjData(mw)
        dw.qvel[0] = U
        mujoco.mj_forward(mw, dw)
        return mw, dw

    mw, dw = welded(d0)
    Aw, _ = continuous_jacobians(mw, dw)
    e = 1e-5
    bw = (welded(d0 + e)[1].qacc - welded(d0 - e)[1].qacc) / (2 * e)
    np.testing.assert_allclose(A_r, Aw, atol=1e-6 * np.abs(Aw).max())
    np.testing.assert_allclose(b_r[6:], bw, atol=1e-5 * np.abs(bw).max())


# ------------------------------------------------------------------ the vehicle
@pytest.fixture(scope="module")
def vehicle():
    return Vehicle()


@pytest.fixture(scope="module")
def lin(vehicle):
    return linearize_vehicle(vehicle, SPEED, DEPTH)


def test_kinematic_rows_and_decoupling(lin) -> None:
    A, B = lin.A, lin.B
    scale = np.abs(A).max()
    th0 = lin.trim.pitch_rad
    # dtheta/dt = q exactly; dz/dt = -U cos(theta0) theta + cos(theta0) w with the actual U
    np.testing.assert_allclose(A[0], [0.0, 0.0, 1.0, 0.0], atol=1e-8 * scale)
    np.testing.assert_allclose(A[3], [-lin.speed_mps * np.cos(th0), np.cos(th0), 0.0, 0.0],
                               rtol=1e-6, atol=1e-8 * scale)
    assert lin.speed_mps == pytest.approx(SPEED, rel=1e-6)
    # depth does not feed back at 20 m (buoyancy constant below the surface)
    np.testing.assert_allclose(A[:, 3], 0.0, atol=1e-8 * scale)
    assert B[0, 0] == pytest.approx(0.0, abs=1e-8 * np.abs(B).max())
    assert B[3, 0] == pytest.approx(0.0, abs=1e-8 * np.abs(B).max())
    # positive delta pitches the nose up (eq. 13's B[2] > 0)
    assert B[2, 0] > 0
    # lateral states decouple by symmetry; surge only weakly (trim incidence ~ 0)
    for name in ("v", "p", "r", "phi", "psi", "north", "east"):
        assert lin.coupling[name] < 1e-6, name
    assert lin.coupling["u"] < 1e-2
    assert np.max(np.abs(lin.trim_residual)) < 1e-8


def test_two_epsilons_agree(vehicle, lin) -> None:
    """Central differences at eps = 1e-7 and 3e-8 agree (both in the converged range).

    The theta column is a small remainder (1e-2 to 1e-4 of the row) of two large terms that
    cancel: turning the body at fixed world velocity changes the incidence, and the
    coordinate change puts that back into the w column. The ellipsoid model's lift is
    strongly curved at small incidence for thin ellipsoids (the hull's, and thin fins'), so
    steps above ~1e-5 bias that remainder; the manoeuvring model's quadratic drag w|w| has a
    kink at 0 whose central difference is eps (a bias linear in the step: 0.2 % of A[w,theta]
    at 1e-6).  1e-7 is the default for these reasons.
    """
    lin2 = linearize_vehicle(vehicle, SPEED, DEPTH, eps=3e-8)
    for M1, M2 in ((lin.A, lin2.A), (lin.B, lin2.B)):
        row = np.abs(M1).max(axis=1, keepdims=True)
        assert np.all(np.abs(M2 - M1) <= 1e-4 * np.abs(M1) + 1e-6 * row)


def test_transition_route_converges_to_continuous_at_first_order() -> None:
    """mjd_transitionFD + matrix log tends to the continuous Jacobian as dt -> 0, error ~ dt."""
    errs = []
    for dt in (0.001, 0.0005):
        v = Vehicle(VehicleVariant(timestep_s=dt))
        lc = linearize_vehicle(v, SPEED, DEPTH, method="continuous")
        lt = linearize_vehicle(v, SPEED, DEPTH, method="transition")
        errs.append(max(np.abs(lt.A - lc.A).max() / np.abs(lc.A).max(),
                        np.abs(lt.B - lc.B).max() / np.abs(lc.B).max()))
    assert errs[1] < 0.15
    assert 1.6 < errs[0] / errs[1] < 2.5  # first order in dt


def test_linear_model_reproduces_small_amplitude_response() -> None:
    """A 1e-4 rad plane step: MuJoCo's response and the linear model driven by the same
    (servo-lagged) actual plane angle agree over the first 1.5 s.

    Run at a 1 ms physics step (at 5 ms the time discretisation of the fastest heave-pitch
    mode alone differs from the exact solution by a few percent for a stiff vehicle such as
    the REMUS-size starting model) and with a 1 s servo
    lag: the plane's own rotation rate adds an incidence ``delta_dot * (x_centre - x_hinge) / U``
    that a model with the plane angle as its only input cannot have (2.4 % of the peak pitch
    rate with the default 0.1 s lag, 0.5 % with 1 s). A 10 % error in B or A[q, q] gives > 8 %.
    """
    vehicle = Vehicle(VehicleVariant(timestep_s=0.001, servo_timeconst_s=1.0))
    lin = linearize_vehicle(vehicle, SPEED, DEPTH)
    tr = lin.trim
    vehicle.reset(depth_m=DEPTH, speed_mps=SPEED)
    x0 = vehicle.marine_state().x()
    vehicle.set_plane_command(tr.delta_cmd_rad + 1e-4)
    n = int(round(1.5 / vehicle.dt))
    xs, ds = [], [vehicle.marine_state().delta - tr.delta_rad]
    for _ in range(n):
        vehicle.step(1)
        xs.append(vehicle.marine_state().x() - x0)
        ds.append(vehicle.marine_state().delta - tr.delta_rad)
    xs = np.array(xs)
    ds = np.array(ds)
    Phi, Gam, *_ = signal.cont2discrete((lin.A, lin.B, np.eye(4), np.zeros((4, 1))), vehicle.dt,
                                        method="zoh")
    x = np.zeros(4)
    xl = []
    for du in 0.5 * (ds[:-1] + ds[1:]):  # the plane angle averaged over each step
        x = Phi @ x + Gam[:, 0] * du
        xl.append(x.copy())
    xl = np.array(xl)
    peak = np.abs(xs).max(axis=0)
    assert np.all(peak > 0)
    err = np.abs(xl - xs).max(axis=0) / peak
    assert np.all(err < 0.02), err
