"""The ObjectNav task: episodes, the gymnasium environment and the metrics."""
