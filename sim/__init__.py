"""Simulation around the controller: scenarios, the closed loop, MuJoCo physics, logs, command line."""
