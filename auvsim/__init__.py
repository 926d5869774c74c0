"""The plant side of the AUV depth-control testbed and its closed loop.

Kept import-light on purpose: import the module you need.

* ``auvsim.plant``: the plant side (imports mujoco, never rerun): ``vehicle`` (+ ``hydrodynamics``,
  ``hydrostatics``, ``propulsion``, ``water_inertia``, ``vehicles``, ``trim``, ``frames``): the
  MuJoCo vehicles of ``models/<name>/``; ``frames`` is the only NED/FRD <-> MuJoCo conversion;
  ``linearize``, ``eq13_design``: linearisation at trim and the default vehicle's eq.-13 design;
  ``plants``, ``mujoco_plant``: the three plants (eq. 13, linearised, full); ``sensors``,
  ``disturbance``: what a run's plant measures and faces; ``checks``: derivatives and step
  responses against published references.
* ``auvsim.calibration``: the ellipsoid vehicle's fit to eq. 13.
* ``auvsim.sim``: the simulation loop: ``closed_loop`` (the runner), ``env`` (the plant side as a
  ``dm_env.Environment``), ``factories`` (the plant and controller a scenario names),
  ``streaming`` (a run streamed to its recording).
* ``auvsim.config``: ``scenario`` (the validated TOML schema of a run).
* ``auvsim.results``: ``metrics``, ``plots``, ``recording`` (all Rerun calls), ``runs``
  (``load_run``), ``provenance``, ``run_folder`` (``RunFolder``).
* ``auvsim.study``: thousand-run studies; ``auvsim.cli``: what every experiment script shares.
"""
