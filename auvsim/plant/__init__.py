"""The plant side: the vehicle in MuJoCo, its physics, trim, linearisation and calibration."""
