"""lerobot-jiti: critic-guided Just-in-Time Intervention for LeRobot policies.

Importing this package is cheap on purpose: the plugin's command-line tools import it first, and their
`--help` must not wait ~10 s for torch and LeRobot. The `jiti` policy type, the plugin's environment types and
the `so100_sim` robot type register with LeRobot's config registries when `lerobot_jiti.registration` is
imported (LeRobot does it through the `lerobot_policy_jiti` plugin module at the start of every lerobot-* CLI),
or when one of the config classes below is first used (`from lerobot_jiti import JitiConfig`).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"
# Public config classes, imported (and thereby registered) on first use.
_LAZY_EXPORTS = {
    "JitiConfig": "lerobot_jiti.policies.jiti.configuration_jiti",
    "JitiReachEnvConfig": "lerobot_jiti.envs.reach.configuration_reach",
    "LiberoElegantEnvConfig": "lerobot_jiti.envs.libero_elegant.configuration",
    "SO100SimConfig": "lerobot_jiti.robots.so100_sim.config_so100_sim",
}
__all__ = [*_LAZY_EXPORTS, "__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY_EXPORTS:
        return getattr(importlib.import_module(_LAZY_EXPORTS[name]), name)
    raise AttributeError(f"module 'lerobot_jiti' has no attribute {name!r}")
