<!--
  Scene of the default vehicle (auv): sea water and integrator.  Includes auv.xml; its
  hydrodynamics is hydro.toml's "maneuvering" model (auvsim/plant/hydrodynamics.py).
  MuJoCo world: x north, y west, z up; the free surface is z = 0.
-->
<mujoco model="auv_scene">
  <include file="auv.xml"/>

  <!-- timestep 0.005 s: 200 Hz physics, 20 steps per 0.1 s controller sample.
       density 1025 kg/m^3: sea water (ITTC 2011, 15 C, 35 psu, 1025.9 rounded); read as the
       water density by auvsim, which then turns MuJoCo's own fluid model off (density 0 at run
       time) because the manoeuvring model supplies every hydrodynamic force.
       viscosity 0: no MuJoCo Stokes drag.  gravity 9.81 m/s^2.
       integrator Euler (semi-implicit): the explicit damping of the manoeuvring model and the
       servo loop (omega_n ~ 70 rad/s) are well inside its stability limit at 0.005 s.
       Contacts disabled: nothing here collides. -->
  <option timestep="0.005" density="1025" viscosity="0" gravity="0 0 -9.81"
          integrator="Euler" wind="0 0 0">
    <flag contact="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="sun" pos="0 0 20" dir="0 0 -1" directional="true"/>
    <geom name="sea_surface" type="plane" size="100 100 0.1" pos="0 0 0"
          rgba="0.2 0.45 0.75 0.25" contype="0" conaffinity="0" group="2"/>
    <camera name="side" pos="0 -6 -10" xyaxes="1 0 0 0 0 1" mode="fixed"/>
  </worldbody>
</mujoco>
