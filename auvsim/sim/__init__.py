"""The simulation loop: the dm_control task, the controller protocol, the runner, the run factories."""
