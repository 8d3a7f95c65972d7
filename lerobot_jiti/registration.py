"""Register every LeRobot type the plugin provides: the `jiti` policy, the `libero_elegant` and `jiti_reach`
envs, the `so100_sim` robot and the offline test bases `pi05_tiny` / `pi0_tiny` (each config class registers
itself when its module is imported); and print a refused jiti setting as one line.

Imported by the `lerobot_policy_jiti` plugin module, which LeRobot's plugin discovery imports at the start of
lerobot-train, -eval, -record, -rollout, -replay and -teleoperate. A `JitiSettingsError` (a setting refused
while LeRobot parses the command line, before any env, dataset or robot is built) then ends the CLI with
`error: <what to change>` as its only output, LeRobot's own style for bad options, instead of a traceback
through draccus and LeRobot's parser; every other exception is printed as before. LEROBOT_JITI_TRACEBACK=1
shows the traceback too.
"""

import os
import sys
from types import TracebackType

from lerobot_jiti.envs.libero_elegant.configuration import LiberoElegantEnvConfig
from lerobot_jiti.envs.reach.configuration_reach import JitiReachEnvConfig
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig, JitiSettingsError
from lerobot_jiti.robots.so100_sim.config_so100_sim import SO100SimConfig
from lerobot_jiti.testing.tiny_pi.configuration_tiny_pi import TinyPI0Config, TinyPI05Config

__all__ = ["JitiConfig", "JitiReachEnvConfig", "LiberoElegantEnvConfig", "SO100SimConfig", "TinyPI0Config", "TinyPI05Config"]


def _print_settings_errors_as_one_line(previous_hook):  # noqa: ANN001, ANN202 (sys.excepthook's signature)
    def hook(kind: type[BaseException], error: BaseException, traceback: TracebackType | None) -> None:
        if isinstance(error, JitiSettingsError) and not os.environ.get("LEROBOT_JITI_TRACEBACK"):
            print(f"error: {error}", file=sys.stderr)
            return
        previous_hook(kind, error, traceback)

    hook.lerobot_jiti = True
    return hook


if not getattr(sys.excepthook, "lerobot_jiti", False):
    sys.excepthook = _print_settings_errors_as_one_line(sys.excepthook)
