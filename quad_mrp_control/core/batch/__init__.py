"""N vehicles at once: numpy arrays with a leading vehicle axis (law, dynamics, campaigns)."""
