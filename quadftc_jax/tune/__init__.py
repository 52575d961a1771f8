"""Gain tuning by gradient descent through the closed loop (optax), with held-out validation."""
