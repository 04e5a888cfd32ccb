"""Host-side access to the C firmware core (build, load, generated config)."""
