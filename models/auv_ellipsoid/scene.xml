<!--
  Scene for the AUV: sea water, fluid-model options, integrator.  Includes auv.xml.
  MuJoCo world: x north, y west, z up; the free surface is z = 0 (drawn, not simulated).
-->
<mujoco model="auv_scene">
  <include file="auv.xml"/>

  <!-- timestep 0.005 s: 200 Hz physics, 20 steps per 0.1 s controller sample.
       density 1025 kg/m^3: sea water (ITTC 2011, 15 C, 35 psu, 1025.9 rounded).
       viscosity 0.00122 Pa s: dynamic viscosity of sea water at 15 C (ITTC 2011); MuJoCo
       uses it only for the (negligible here) Stokes term.
       gravity 9.81 m/s^2.
       integrator Euler (semi-implicit): measured, not assumed.  Halving the step changes a
       0.05 rad plane doublet's depth trajectory at 5 m/s by 0.071 % under Euler, 0.066 %
       under implicit and 0.36 % under implicitfast for this vehicle; on the REMUS-sized
       vehicle it was calibrated from, implicitfast gave 19 % (its symmetrised drag
       derivative is a poor Jacobian of the slender-hull drag), Euler 0.10 %.  Euler is also
       the cheapest.  The fastest modes (servo loop -80 and -63 1/s, roll -17 1/s) are inside
       its stability limit at 0.005 s; it diverges from about 0.012 s (models/auv_ellipsoid/README.md).
       VehicleVariant(integrator=...) selects implicitfast or implicit for comparison.  The
       added-mass acceleration term is in the mass matrix (auvsim/plant/hydrodynamics.py) under
       every integrator.
       wind = ocean current (MuJoCo world frame), set at run time by Vehicle.set_current.
       Contacts disabled: nothing here collides. -->
  <option timestep="0.005" density="1025" viscosity="0.00122" gravity="0 0 -9.81"
          integrator="Euler" wind="0 0 0">
    <flag contact="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="sun" pos="0 0 20" dir="0 0 -1" directional="true"/>
    <!-- Free surface, visual only (no mass, no contacts, no fluid interaction). -->
    <geom name="sea_surface" type="plane" size="100 100 0.1" pos="0 0 0"
          rgba="0.2 0.45 0.75 0.25" contype="0" conaffinity="0" group="2"/>
    <camera name="side" pos="0 -6 -10" xyaxes="1 0 0 0 0 1" mode="fixed"/>
  </worldbody>
</mujoco>
