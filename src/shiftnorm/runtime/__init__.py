"""Machinery around one training run: checkpoints, stop signals, progress, MLflow tracking, videos, memory."""
