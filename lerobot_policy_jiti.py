"""LeRobot plugin entry point: importing it registers the `jiti` policy type (and the project's env types)."""

import lerobot_jiti  # noqa: F401
