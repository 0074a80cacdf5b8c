"""reff_policy: PPO, baselines, the policy node, training and evaluation (docs/training.md)."""
