<!--
  Torpedo AUV for the depth-control testbed (3.644 m x 0.3036 m spheroid), calibrated so its
  linearisation at U = 5 m/s comes as close to the paper's eq. 13 as plausible physics allows
  [C]; the REMUS-100-class numbers it started from are quoted where they still apply.

  Frames (see models/auv_ellipsoid/README.md and auvsim/plant/frames.py): MuJoCo world x north, y west, z up,
  free surface at z = 0; body x forward, y port, z up, body origin = centre of buoyancy (CB).
  Units: SI (m, kg, s, N, rad).  Every physical number of the vehicle lives in this file;
  auvsim/ derives the rest (displaced volume, added-mass matrix, trim).

  Provenance keys used in the comments:
    [F]  T. I. Fossen, PythonVehicleSimulator, vehicles/remus100.py (REMUS 100 as a
         prolate spheroid: L = 1.6 m, D = 0.19 m, m = rho*V, r_bg = [0, 0, 0.02] m FRD,
         spheroid inertia, axial drag C_d = 0.42 on the frontal area from Allen, Vorus and
         Prestero (2000), stern-plane limit 30 deg) and Fossen (2021), Handbook of Marine
         Craft Hydrodynamics and Motion Control, 2nd ed., ch. 8.
    [P]  T. Prestero (2001), Verification of a six-degree of freedom simulation model for the
         REMUS autonomous underwater vehicle, MIT/WHOI MSc thesis (fin planform area
         S_fin = 6.65e-3 m^2, fin lift slope c_L_alpha = 3.12 /rad, hull body-lift
         coefficient Z_uwl = -28.6 kg/m).
    [H]  S. F. Hoerner (1965), Fluid-Dynamic Drag (flat plate normal to flow C_D ~ 1.17,
         circular cylinder cross-flow C_D ~ 1.1, turbulent flat-plate friction).
    [M]  MuJoCo ellipsoid fluid model (mujoco.readthedocs.io, computation/fluid.html);
         force laws quoted in models/auv_ellipsoid/README.md.
    [A]  Engineering assumption for this testbed, stated where used.
    [C]  Calibration against eq. 13: experiments/calibrate_vehicle.py (auvsim/plant/calibration/,
         bounds and their reasons in models/auv_ellipsoid/README.md, 'Calibration against eq. 13').
-->
<mujoco model="auv">
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <!-- Net buoyancy B - W in N (positive = light).  0: neutrally buoyant, the testbed's
         nominal (eq. 13 has no net-buoyancy term) [A].  The displaced volume is derived as
         V = (m g + net_buoyancy) / (rho g) at load, so mass edits keep the trim. -->
    <numeric name="net_buoyancy" data="0"/>
    <!-- Stern-plane servo rate limit, rad/s (~57 deg/s, a typical small-AUV fin servo) [A].
         Enforced in auvsim/plant/vehicle.py on the servo's filtered setpoint every physics step. -->
    <numeric name="plane_rate_limit" data="1.0"/>
  </custom>

  <default>
    <default class="auv">
      <!-- Hydrodynamic shapes carry no mass (the bodies' <inertial> does) and no contacts. -->
      <geom type="ellipsoid" fluidshape="ellipsoid" mass="0" contype="0" conaffinity="0"
            group="1" rgba="0.95 0.75 0.1 1"/>
      <default class="hull">
        <!-- fluidcoef = [blunt drag, slender drag, angular drag, Kutta lift, Magnus lift] [M].
             blunt 0.05247: axial drag rho*c*pi*b^2*u^2 = 1/2 rho C_D0 pi b^2 u^2 with C_D0 = 0.1049
               [C] (range 0.1-0.4: streamlined to REMUS's 0.42 [F]); MuJoCo's drag is isotropic in
               direction, so it also adds -rho c pi b^2 U to the heave damping Z_w;
             slender 0: skin friction is inside C_D0;
             angular 0.175: pitch/yaw cross-flow moment of an ellipsoid with sectional
               C_Dc = 1.1 [H], rho*C_Dc/2*(8/15)*b*a^4 = rho*c_ang*(8 pi/15)*b*a^4 => c_ang = C_Dc/(2 pi);
             Kutta 0.002568: hull normal force Z = -c_K rho pi (a^2 - b^2) U w = -1/2 rho pi b^2 C_Na U w with
               C_Na = 0.7345 /rad [C] (range 0.5-2.5, Prestero/Hoerner 1.5-2 [P][H]); linear
               only for |alpha| < (b/a)^2 rad (MuJoCo's kinked ellipsoid lift, models/auv_ellipsoid/README.md);
             Magnus 0: no spinning bodies. -->
        <geom fluidcoef="0.0524747 0 0.175 0.0025683 0"/>
      </default>
      <default class="fin">
        <!-- Fixed vertical fin [C]: elliptic planform pi*0.09109*0.1215 = 0.03476 m^2, the
             stern plane's; size = semi-chord (x), semi-thickness (y), semi-span (z), m.  The thickness
             is that of the FLUID ellipsoid, 0.5 x the semi-chord: MuJoCo's Kutta lift is
             linear only for tan(alpha) < (c/a)^2; at c/a = 0.5 it stays within 5 % of linear to
             5 deg and 15 % to 10 deg (models/auv_ellipsoid/README.md) [C].
             blunt 0.0244: with slender 0.0056 gives the profile drag C_D0 = 0.03 on the planform
               (Hoerner section drag plus interference [H]);
             slender 0.0056: turbulent friction C_f ~ 0.0056 per side at Re ~ 4e5 [H];
             angular 1.5: MuJoCo default [M];
             Kutta 1.167: small-incidence lift slope c_L_alpha = 2 c_K (a^2 - c^2)/(a c) = 3.5 /rad
               on the planform [C] (range 1.5-3.5; Prestero's REMUS fin 3.12 [P]);
             Magnus 0. -->
        <geom size="0.0910898 0.0455449 0.121453" fluidcoef="0.0244 0.0056 1.5 1.16667 0" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="plane">
        <!-- Stern-plane half, same planform and fluid ellipsoid as a fin but horizontal:
             size = semi-chord (x), semi-span (y), semi-thickness (z), m; same coefficients [C]. -->
        <geom size="0.0910898 0.121453 0.0455449" fluidcoef="0.0244 0.0056 1.5 1.16667 0" rgba="0.8 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Default pose: level at 10 m depth (z = -10 in MuJoCo's z-up world). -->
    <body name="auv" pos="0 0 -10" childclass="auv">
      <freejoint name="auv_root"/>
      <!-- Hull + internals: 177.5 kg; with the 2.735 kg stern plane the vehicle weighs
           180.3 kg = rho*V of the 3.644 x 0.3036 m spheroid (1025*4/3*pi*1.822*0.1518^2) [C].
           CG 0.004321 m below the CB (BG = 0.01423 D [C], range 0.01-0.2 D; REMUS 0.02 m [F]);
           x puts the whole-vehicle CG (hull + plane at x = -1.776 m) exactly under the CB.
           Inertia: Ixx = 2/5 m b^2, Iyy = Izz = m (k L)^2 with the pitch radius of gyration
           k = 0.28 L [C] (range 0.18-0.28 L; the homogeneous spheroid's is 0.224 L), kg m^2. -->
      <inertial pos="0.0273657 0 -0.0043877" mass="177.545" diaginertia="1.63684 184.793 184.793"/>
      <!-- Hull: prolate spheroid, semi-axes a = 1.822 m (L = 3.644 m), b = 0.1518 m (D = 0.3036 m,
           fineness 12) [C] (ranges L 1-6 m, L/D 5-12). -->
      <geom name="hull" class="hull" size="1.8218 0.151816 0.151816"/>
      <!-- Fixed fins at the plane's station, where the spheroid radius is
           0.1518*sqrt(1-(-1.731/1.822)^2) = 0.0474 m; fin centres at 0.0474 + 0.1215 = 0.1689 m from the
           axis, 0.04554 m (chord/4) aft of the plane's shaft [C]. -->
      <geom name="fin_top" class="fin" pos="-1.77625 0 0.168858"/>
      <geom name="fin_bottom" class="fin" pos="-1.77625 0 -0.168858"/>
      <site name="cb" pos="0 0 0" size="0.01" rgba="0 0 1 1"/>
      <!-- Propeller: thrust along the body x axis through the hull axis (no pitch moment), at
           the tail [A]. -->
      <site name="thruster" pos="-1.8218 0 0" size="0.01" rgba="0 1 0 1"/>
      <!-- Stern plane: one all-moving plane (port + starboard halves on one shaft) hinged at
           its quarter chord, x = -1.731 m = -0.95 L/2 [C] (range -0.95..-0.80 L/2), so the
           elliptic halves' centres (mid-chord) sit 0.04554 m (= chord/4) aft of the shaft.  Root chord
           0.1822 m = 0.6 D, span of a half 0.2429 m = 0.8 D [C]. -->
      <body name="stern_plane" pos="-1.73071 0 0">
        <!-- Hinge about body +y (port): +angle = leading edge down = nose-up moment,
             the paper's +delta.  armature 11.13 kg m^2: servo rotor inertia reflected through
             its gearbox, scaled with kp below to keep the position-loop bandwidth [A][C]. -->
        <joint name="stern_plane" type="hinge" axis="0 1 0" armature="11.1305"/>
        <!-- Two aluminium halves, 1.368 kg each (pi*0.09109*0.1215*0.01457 m^3 * 2700 kg/m^3: a plate
             of 0.08 x chord, standing for a 12 % section) [C]; elliptic plates at y = +-0.1689 m:
             Ixx = 2 m (b^2/4 + t^2/12 + y^2), Iyy = 2 m (a^2/4 + t^2/12), Izz = 2 m ((a^2+b^2)/4 + y^2), kg m^2. -->
        <inertial pos="-0.0455449 0 0" mass="2.73534" diaginertia="0.0881281 0.00572244 0.0937537"/>
        <geom name="plane_port" class="plane" pos="-0.0455449 0.168858 0"/>
        <geom name="plane_stbd" class="plane" pos="-0.0455449 -0.168858 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Stern-plane servo.  ctrl = commanded plane angle (rad), limited to +-0.5236 rad
         (30 deg) [F].  timeconst 0.1 s: first-order lag of the commanded angle (filterexact),
         a fast AUV fin servo [A] (Fossen's remus100 uses a slow 1 s); the rate limit
         is 'plane_rate_limit' above.  kp 5.565e+04 N m/rad = 200 x the plane's hinge-moment stiffness
         at 7 m/s (so the plane does not yield to its hinge moment) [C], kv 1575 N m s/rad: a
         critically damped position loop, omega_n = sqrt(kp/armature) ~ 70 rad/s, far faster than
         the lag [A]. -->
    <position name="stern_plane_servo" joint="stern_plane" kp="55652.6" kv="1574.97"
              timeconst="0.1" ctrlrange="-0.5236 0.5236"/>
    <!-- Thruster: force along the body x axis, N; 0..440 N = 1.5 x the axial drag at
         7 m/s [C]. -->
    <motor name="thruster" site="thruster" gear="1 0 0 0 0 0" ctrlrange="0 440"/>
  </actuator>

  <keyframe>
    <!-- qpos = [x y z qw qx qy qz, stern_plane]; at rest, level, 10 m deep. -->
    <key name="level_10m" qpos="0 0 -10 1 0 0 0 0"/>
  </keyframe>
</mujoco>
