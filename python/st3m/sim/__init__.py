"""The simulator: vehicle file, batched dynamics, trim, the plant (physics, randomisation, estimate)."""
