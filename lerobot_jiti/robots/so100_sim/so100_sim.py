"""The `so100_sim` robot: `so100_follower`'s interface over a MuJoCo scene (`scene.xml`).

Each `send_action` sets the six position servos' targets (after `max_relative_target`, exactly as the real
arm caps them) and advances simulated time by 1/control_fps; `get_observation` reads the joints back in the
arm's units and renders the cameras. `connect` loads the scene and resets it (the cube placed by the seeded
RNG); `reset_scene` does that again on demand.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from functools import cached_property
from pathlib import Path

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.robots.utils import ensure_safe_goal_position
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_jiti.robots.so100_sim.config_so100_sim import SO100SimCameraConfig, SO100SimConfig

logger = logging.getLogger(__name__)

SCENE = Path(__file__).with_name("scene.xml")
#: The SO-100's motors, in LeRobot's order (`so100_follower` uses the same names).
MOTORS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
SETTLE_S = 0.3


class SimCamera:
    """A camera of the scene, rendered on demand (one MuJoCo renderer per rendering thread)."""

    def __init__(self, robot: SO100Sim, name: str, config: SO100SimCameraConfig):
        self.robot = robot
        self.name = name
        self.view = config.view or name
        self.width, self.height, self.fps = config.width, config.height, config.fps
        self.shadows = config.shadows
        self._renderers: dict[int, object] = {}

    @property
    def is_connected(self) -> bool:
        return self.robot.is_connected

    def read_latest(self) -> np.ndarray:
        """(height, width, 3) uint8 RGB image of the current scene."""
        import mujoco

        thread = threading.get_ident()
        if thread not in self._renderers:  # GL contexts belong to the thread that made them
            renderer = mujoco.Renderer(self.robot.model, self.height, self.width)
            if not self.shadows:  # scene flags persist across update_scene: set once per renderer
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            self._renderers[thread] = renderer
        renderer = self._renderers[thread]
        renderer.update_scene(self.robot.data, camera=self.view)
        return renderer.render().copy()

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()


class SO100Sim(Robot):
    """A simulated SO-100 follower arm (see the module docstring)."""

    config_class = SO100SimConfig
    name = "so100_sim"

    def __init__(self, config: SO100SimConfig):
        super().__init__(config)
        self.config = config
        self.cameras = {name: SimCamera(self, name, cam) for name, cam in config.cameras.items()}
        self.model = None
        self.data = None
        self._rng = np.random.default_rng(config.seed)

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        return {**self.action_features, **{name: (cam.height, cam.width, 3) for name, cam in self.cameras.items()}}

    @cached_property
    def action_features(self) -> dict[str, type]:
        return {f"{motor}.pos": float for motor in MOTORS}

    @property
    def is_connected(self) -> bool:
        return self.data is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # the simulated servos are calibrated by construction (zero = middle of the range)

    def calibrate(self) -> None:
        logger.info("%s is simulated: nothing to calibrate", self)

    def configure(self) -> None:
        """Nothing to write to simulated servos (gains live in scene.xml)."""

    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display
        import mujoco

        self.model = mujoco.MjModel.from_xml_path(str(SCENE))
        self.data = mujoco.MjData(self.model)
        self._steps_per_action = max(1, round(1.0 / (self.config.control_fps * self.model.opt.timestep)))
        self._joint_ids = [self.model.joint(m).id for m in MOTORS]
        self._ranges = {m: tuple(self.model.jnt_range[j]) for m, j in zip(MOTORS, self._joint_ids, strict=True)}
        self.reset_scene()
        for camera in self.cameras.values():
            camera.read_latest()  # make the GL context now, not inside the first control tick
        logger.info("%s connected (MuJoCo %s, %d physics steps per action)", self, mujoco.__version__,
                    self._steps_per_action)

    def reset_scene(self) -> None:
        """Arm at zero, cube at a fresh seeded position on the table, scene settled."""
        import mujoco

        self._require_connected()
        mujoco.mj_resetData(self.model, self.data)
        cube = self.model.joint("cube")
        noise = self.config.object_position_noise_m
        start = self.model.body("cube").pos.copy()
        start[:2] += self._rng.uniform(-noise, noise, size=2)
        self.data.qpos[cube.qposadr[0] : cube.qposadr[0] + 3] = start
        self.data.ctrl[:] = 0.0
        for _ in range(round(SETTLE_S / self.model.opt.timestep)):
            mujoco.mj_step(self.model, self.data)

    # --- units ------------------------------------------------------------------------------------------
    def _to_joint(self, motor: str, value: float) -> float:
        low, high = self._ranges[motor]
        if motor == "gripper":
            return low + (high - low) * value / 100.0
        if self.config.use_degrees:
            return math.radians(value)
        return low + (high - low) * (value + 100.0) / 200.0

    def _from_joint(self, motor: str, angle: float) -> float:
        low, high = self._ranges[motor]
        if motor == "gripper":
            return 100.0 * (angle - low) / (high - low)
        if self.config.use_degrees:
            return math.degrees(angle)
        return 200.0 * (angle - low) / (high - low) - 100.0

    def _present_position(self) -> dict[str, float]:
        return {m: float(self._from_joint(m, float(self.data.qpos[self.model.jnt_qposadr[j]])))
                for m, j in zip(MOTORS, self._joint_ids, strict=True)}

    # --- the Robot interface ----------------------------------------------------------------------------
    def get_observation(self) -> dict:
        self._require_connected()
        observation: dict = {f"{m}.pos": v for m, v in self._present_position().items()}
        for name, camera in self.cameras.items():
            observation[name] = camera.read_latest()
        return observation

    def send_action(self, action: dict) -> dict:
        """Move the servos toward the goal for 1/control_fps simulated seconds; returns the goal actually sent."""
        import mujoco

        self._require_connected()
        goal = {key.removesuffix(".pos"): float(value) for key, value in action.items() if key.endswith(".pos")}
        unknown = set(goal) - set(MOTORS)
        if unknown:
            raise ValueError(f"{self}: unknown motors {sorted(unknown)} in the action (motors: {list(MOTORS)})")
        not_finite = [m for m, v in goal.items() if not math.isfinite(v)]
        if not_finite:
            raise ValueError(f"{self}: refusing a non-finite goal for {not_finite}: {goal}")
        if self.config.max_relative_target is not None:
            present = self._present_position()
            limit = self.config.max_relative_target
            limit = float(limit) if not isinstance(limit, dict) else {m: float(limit[m]) for m in goal}
            goal = ensure_safe_goal_position({m: (g, present[m]) for m, g in goal.items()}, limit)
        for motor, value in goal.items():
            low, high = self._ranges[motor]
            self.data.ctrl[self.model.actuator(motor).id] = min(max(self._to_joint(motor, value), low), high)
        for _ in range(self._steps_per_action):
            mujoco.mj_step(self.model, self.data)
        return {f"{motor}.pos": value for motor, value in goal.items()}

    def disconnect(self) -> None:
        self._require_connected()
        for camera in self.cameras.values():
            camera.close()
        self.model = self.data = None
        logger.info("%s disconnected", self)

    def _require_connected(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected: call connect() first")
