"""The control law of the paper, equation by equation (plain numpy)."""
