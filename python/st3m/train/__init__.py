"""Stage I training (PPO + the progressive curriculum). Needs the [train] extra."""
