"""Environment types of the plugin (`--env.type=libero_elegant`, `--env.type=jiti_reach`): each config class
registers itself when its module is imported (`lerobot_jiti.registration` imports them all). Nothing is
imported here, so the stdlib-only modules (`libero_elegant.tasks`, `.constraints`) load without LeRobot."""
