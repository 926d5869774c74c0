"""Derive the default vehicle's eq.-13 numbers (models/auv/) and print them.

    python experiments/derive_default_vehicle.py [--speed 5.0]

Compiles models/auv (MjSpec), iterates the plane position and CG height (which change the
rigid-body mass matrix) with ``auvsim.eq13_design.design_for_eq13`` until they settle, and
prints the values that models/auv/auv.xml and hydro.toml must hold, with the implied
physical quantities.  It does not edit the files (one source of truth: the model files;
tests/test_default_vehicle.py checks them against eq. 13).
"""

from __future__ import annotations

import argparse


import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from auvsim import frames  # noqa: E402
from auvsim.eq13_design import design_for_eq13, lamb_spheroid_added_mass  # noqa: E402
from auvsim.vehicles import load_hydro_model, vehicle_dir  # noqa: E402
from mpc.model import PAPER_A, PAPER_B  # noqa: E402


def rigid_uwq(spec: mujoco.MjSpec) -> tuple[np.ndarray, float, float]:
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_crb(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Mf = frames.mat6_mj_to_frd(M[:6, :6])
    idx = [0, 2, 4]
    mass = float(Mf[0, 0])
    return Mf[np.ix_(idx, idx)], mass, mass * float(np.linalg.norm(m.opt.gravity))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=5.0)
    args = ap.parse_args(argv)
    folder = vehicle_dir("auv")
    hm = load_hydro_model(folder / "hydro.toml")
    spec = mujoco.MjSpec.from_file(str(folder / "scene.xml"))
    rho = spec.option.density
    a, b = 1.8218, 0.151816
    Xud, Zwd, Mqd = lamb_spheroid_added_mass(a, b, rho)
    plane = [f for f in hm.fins if f.hinge][0]
    drag_gain = plane.half_rho_S_kg_per_m * plane.drag_coefficient
    hull, pb = spec.body("auv"), spec.body("stern_plane")
    m_h = hull.mass
    m_p = pb.mass
    x_p, z_g = float(pb.pos[0]), 0.0
    for _ in range(20):
        pb.pos = [x_p, 0.0, 0.0]
        hull.ipos = [-m_p * x_p / m_h, 0.0, -z_g * (m_h + m_p) / m_h]
        M, mass, W = rigid_uwq(spec)
        # the plane's drag gain depends on its lift gain (1/2 rho S = K / C_L_alpha)
        des = design_for_eq13(M, W, Xud, Zwd, Mqd, args.speed, np.array(PAPER_A), np.array(PAPER_B),
                              plane_drag_gain_kg_per_m=0.0)
        drag_gain = des.plane_lift_gain_kg_per_m / plane.lift_slope_per_rad * plane.drag_coefficient
        des = design_for_eq13(M, W, Xud, Zwd, Mqd, args.speed, np.array(PAPER_A), np.array(PAPER_B),
                              plane_drag_gain_kg_per_m=drag_gain)
        if abs(des.plane_x_m - x_p) < 1e-10 and abs(des.z_G_m - z_g) < 1e-12:
            break
        x_p, z_g = des.plane_x_m, des.z_G_m
    print(f"Lamb added mass: X_udot {Xud:.6g} kg, Z_wdot {Zwd:.6g} kg, M_qdot {Mqd:.6g} kg m^2")
    print(f"rigid mass (u, w, q) FRD at the CB:\n{np.array2string(M, precision=6)}")
    print("auv.xml:")
    print(f"  stern_plane body pos x = {des.plane_x_m:.6f} m")
    print(f"  hull inertial pos = ({-m_p * des.plane_x_m / m_h:.6f}, 0, {-des.z_G_m * (m_h + m_p) / m_h:.7f}) m"
          f"  (whole-vehicle z_G = {des.z_G_m * 1e3:.4f} mm below the CB)")
    print("hydro.toml:")
    print(f"  Zqdot = Mwdot = {des.Zqdot_kg_m:.6g}")
    print(f"  stern_plane x = {des.plane_x_m:.6f}, lift_gain = {des.plane_lift_gain_kg_per_m:.6g}")
    print(f"  Zuw = {des.Zuw:.6g}, Zuq = {des.Zuq:.6g}, Muw = {des.Muw:.6g}, Muq = {des.Muq:.6g}")
    print(f"F = {des.F.tolist()}\nG = {des.G.tolist()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
