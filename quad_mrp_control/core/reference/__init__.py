"""References: trajectories in closed form and the buffer of received points."""
