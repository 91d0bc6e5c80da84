"""Training: PPO (stable-baselines3) with the paper's hyper-parameters and baselines; evaluation."""
