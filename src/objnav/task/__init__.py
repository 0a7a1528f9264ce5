"""The ObjectNav task: episodes, the gymnasium environment and the metrics.

Importing this package registers ``objnav/ObjectNav-v0`` with gymnasium (a dictionary entry;
the environment module itself is imported only by ``gymnasium.make``).
"""

from objnav.task.registration import ENV_ID, register_envs

register_envs()

__all__ = ["ENV_ID", "register_envs"]
