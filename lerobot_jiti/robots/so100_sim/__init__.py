"""`--robot.type=so100_sim`: a MuJoCo SO-100 with `so100_follower`'s joints, units and feature keys.

LeRobot finds the robot class from the config class (`SO100SimConfig` -> `SO100Sim`, in this package).
MuJoCo itself is imported only when the robot connects.
"""

from lerobot_jiti.robots.so100_sim.config_so100_sim import SO100SimCameraConfig, SO100SimConfig
from lerobot_jiti.robots.so100_sim.so100_sim import SO100Sim

__all__ = ["SO100Sim", "SO100SimCameraConfig", "SO100SimConfig"]
