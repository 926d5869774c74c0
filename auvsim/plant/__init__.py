"""The plant side: the MuJoCo vehicles, their hydrodynamics, the linear plants, sensors and water.

Imports mujoco, never rerun.
"""
