"""sgd-jax: learning from trajectories via sub-goal discovery, in JAX/MJX."""
