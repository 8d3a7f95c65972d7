"""Environment types registered by the plugin (`--env.type=...`)."""

from lerobot_jiti.envs.reach.configuration_reach import JitiReachEnvConfig

__all__ = ["JitiReachEnvConfig"]
