"""The simulation loop: the closed-loop runner, the dm_env environment and the run factories."""
