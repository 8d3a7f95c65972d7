"""LeRobot plugin entry point: importing it registers the `jiti` policy type (and the project's env and robot types)."""

import lerobot_jiti.registration  # noqa: F401
