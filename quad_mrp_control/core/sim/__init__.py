"""Simulation: the vehicle dynamics, the flips, the closed loop and the simulator's stepper."""
