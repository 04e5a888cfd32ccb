"""Controllers that turn an observation into an actuator command (the learned policy, baselines)."""
