"""lerobot-jiti: critic-guided Just-in-Time Intervention for LeRobot policies.

Importing this package (LeRobot does it through the `lerobot_policy_jiti` plugin module) registers the
`jiti` policy type, the plugin's environment types and the `so100_sim` robot type with LeRobot's config registries.
"""

from lerobot_jiti.envs import JitiReachEnvConfig
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.robots import SO100SimConfig

__version__ = "0.1.0"
__all__ = ["JitiConfig", "JitiReachEnvConfig", "SO100SimConfig", "__version__"]
