"""Robot types registered by the plugin (`--robot.type=...`)."""

from lerobot_jiti.robots.so100_sim import SO100SimConfig

__all__ = ["SO100SimConfig"]
