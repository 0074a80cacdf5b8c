"""reff_policy: PPO, the baselines, the policy node, training, evaluation and the grid (docs/training.md)."""
