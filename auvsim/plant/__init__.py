"""The plant side: the vehicle in MuJoCo, its hydrodynamics, the linear plants, the state record.

Imports mujoco (and dm_control for :mod:`auvsim.plant.physics`), never rerun.
"""
