<!--
  The default vehicle: the testbed's torpedo AUV rebuilt on the manoeuvring model so that its
  linearisation at U = 5 m/s is the paper's eq. 13 (within 1 % per non-zero entry,
  tests/test_default_vehicle.py).  Hull, mass, inertia and fins are those of the calibrated
  ellipsoid vehicle (models/auv_ellipsoid, [C] there); the numbers eq. 13 forces are derived by
  experiments/derive_default_vehicle.py (auvsim/plant/eq13_design.py) and marked [E13].  Which of
  them are implausible for a real vehicle: README.md here.

  Frames: MuJoCo world x north, y west, z up, free surface at z = 0; body x forward, y port,
  z up, body origin = centre of buoyancy (CB).  SI units.  Hydrodynamics: hydro.toml.
-->
<mujoco model="auv">
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <!-- Net buoyancy B - W in N: 0, neutral (eq. 13 has no net-buoyancy term) [A]. -->
    <numeric name="net_buoyancy" data="0"/>
    <!-- Stern-plane servo rate limit, rad/s (~57 deg/s, a small-AUV fin servo) [A]. -->
    <numeric name="plane_rate_limit" data="1.0"/>
  </custom>

  <default>
    <default class="auv">
      <!-- Visual shapes: no mass, no contacts, no fluid (the manoeuvring model is hydro.toml). -->
      <geom mass="0" contype="0" conaffinity="0" group="1" rgba="0.95 0.75 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="auv" pos="0 0 -10" childclass="auv">
      <freejoint name="auv_root"/>
      <!-- Hull + internals 177.545 kg; with the 2.735 kg stern plane the vehicle has 180.28 kg =
           rho V of the 3.644 x 0.3036 m spheroid [C].  Whole-vehicle CG 7.7 mm below the CB
           [E13: z_G from eq. 13's A[q, theta]]; the hull's x offset balances the plane, so the CG
           is under the CB.  Hull inertia about its own CG as the calibrated vehicle's:
           Ixx = 2/5 m b^2, Iyy = Izz = m (0.28 L)^2 [C]. -->
      <inertial pos="0.039986 0 -0.0081535" mass="177.545" diaginertia="1.63684 184.793 184.793"/>
      <geom name="hull" type="ellipsoid" size="1.8218 0.151816 0.151816"/>
      <site name="cb" pos="0 0 0" size="0.01" rgba="0 0 1 1"/>
      <!-- Fixed vertical fins (lift: hydro.toml fin "fins"), drawn at their centre of pressure. -->
      <geom name="fin_top" type="box" size="0.0911 0.005 0.1215" pos="-1.77625 0 0.168858" rgba="0.2 0.2 0.2 1"/>
      <geom name="fin_bottom" type="box" size="0.0911 0.005 0.1215" pos="-1.77625 0 -0.168858" rgba="0.2 0.2 0.2 1"/>
      <!-- Tail boom carrying the stern plane behind the hull [E13: eq. 13's B[q] / B[w] puts the
           plane's centre of pressure at x = -2.595418 m, aft of the hull's end at -1.822 m]. -->
      <geom name="boom" type="capsule" fromto="-1.75 0 0 -2.595418 0 0" size="0.02" rgba="0.3 0.3 0.3 1"/>
      <site name="thruster" pos="-1.8218 0 0" size="0.01" rgba="0 1 0 1"/>
      <body name="stern_plane" pos="-2.595418 0 0">
        <!-- Hinge about body +y: + angle = leading edge down = nose-up moment, the paper's
             +delta.  armature 11.13 kg m^2 with kp/kv below: the calibrated vehicle's 70 rad/s
             critically damped position loop [C]. -->
        <joint name="stern_plane" type="hinge" axis="0 1 0" armature="11.1305"/>
        <!-- Two aluminium halves, 2.735 kg in all [C], centred on the shaft (no hinge moment from
             gravity); inertia as the calibrated plane's, kg m^2. -->
        <inertial pos="0 0 0" mass="2.73534" diaginertia="0.0881281 0.00572244 0.0937537"/>
        <geom name="plane_port" type="box" size="0.0911 0.1215 0.006" pos="0 0.168858 0" rgba="0.8 0.1 0.1 1"/>
        <geom name="plane_stbd" type="box" size="0.0911 0.1215 0.006" pos="0 -0.168858 0" rgba="0.8 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Stern-plane servo as the calibrated vehicle's: +-0.5236 rad (30 deg), lag 0.1 s,
         kp 5.565e4 N m/rad, kv 1575 N m s/rad [C]. -->
    <position name="stern_plane_servo" joint="stern_plane" kp="55652.6" kv="1574.97"
              timeconst="0.1" ctrlrange="-0.5236 0.5236"/>
    <!-- Thruster: force along body x, 0..440 N [C]. -->
    <motor name="thruster" site="thruster" gear="1 0 0 0 0 0" ctrlrange="0 440"/>
  </actuator>

  <keyframe>
    <key name="level_10m" qpos="0 0 -10 1 0 0 0 0"/>
  </keyframe>
</mujoco>
