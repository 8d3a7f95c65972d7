"""Environment types registered by the plugin (`--env.type=...`)."""

from lerobot_jiti.envs.libero_elegant.configuration import LiberoElegantEnvConfig
from lerobot_jiti.envs.reach.configuration_reach import JitiReachEnvConfig

__all__ = ["JitiReachEnvConfig", "LiberoElegantEnvConfig"]
