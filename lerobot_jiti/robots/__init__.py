"""Robot types of the plugin (`--robot.type=so100_sim`), registered by `lerobot_jiti.registration`."""
