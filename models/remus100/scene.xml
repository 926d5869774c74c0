<!--
  Scene for the REMUS 100: sea water and integrator.  Includes remus100.xml; hydrodynamics in
  hydro.toml (maneuvering model, auvsim/plant/hydrodynamics.py).
  MuJoCo world: x north, y west, z up; the free surface is z = 0.
-->
<mujoco model="remus100_scene">
  <include file="remus100.xml"/>

  <!-- timestep 0.005 s (20 steps per 0.1 s control sample); density 1030 kg/m^3, Prestero's
       sea water [P]; gravity 9.81 m/s^2 [P]; integrator Euler (semi-implicit), as the default
       vehicle.  viscosity 0: no MuJoCo fluid forces act (the geoms have none). -->
  <option timestep="0.005" density="1030" viscosity="0" gravity="0 0 -9.81"
          integrator="Euler" wind="0 0 0">
    <flag contact="disable"/>
  </option>

  <worldbody>
    <light name="sun" pos="0 0 20" dir="0 0 -1" directional="true"/>
    <geom name="sea_surface" type="plane" size="50 50 0.1" pos="0 0 0"
          rgba="0.2 0.45 0.75 0.25" contype="0" conaffinity="0" group="2"/>
  </worldbody>
</mujoco>
