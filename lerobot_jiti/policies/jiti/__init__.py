"""The `jiti` policy type: configuration_, modeling_ and processor_ modules, LeRobot's naming."""
