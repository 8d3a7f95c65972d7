"""`--robot.type=so100_sim`: a simulated SO-100 arm with the exact interface of `so100_follower`.

Same joint names, units (degrees, gripper 0..100; or LeRobot's legacy -100..100 with `use_degrees=false`),
observation/action keys and `max_relative_target` semantics as LeRobot's `so100_follower`, so a checkpoint
recorded or trained on one runs on the other; the motors and cameras are a MuJoCo scene instead of a
Feetech bus and USB cameras.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

#: MuJoCo cameras of the scene a robot camera can render.
SCENE_VIEWS = ("front", "top", "wrist")


@dataclass
class SO100SimCameraConfig:
    """One rendered camera. Given in a dict keyed by the camera name, like `so100_follower`'s cameras."""

    # Image width and height in pixels (what the observation contains).
    width: int = 320
    height: int = 240
    # Nominal frame rate (informational, as for real cameras: one frame is rendered per observation).
    fps: int = 30
    # The scene camera to render: front, top or wrist (mounted on the gripper). Empty = the camera's name.
    view: str = ""
    # Render shadows and reflections. Off by default: rendered on a CPU (EGL through Mesa) they cost ~200 ms
    # per image (measured: 215 ms vs 8 ms for a 64 x 48 frame on a 2-core CPU), which keeps lerobot-record's
    # and lerobot-rollout's real-time loops far below their --fps and shortens every recorded episode.
    shadows: bool = False


def _default_cameras() -> dict[str, SO100SimCameraConfig]:
    return {"front": SO100SimCameraConfig(), "wrist": SO100SimCameraConfig(view="wrist")}


@RobotConfig.register_subclass("so100_sim")
@dataclass
class SO100SimConfig(RobotConfig):
    # Name of this robot instance (logs, calibration file name), as --robot.id of a real arm.
    id: str | None = "so100_sim"
    # Rendered cameras, keyed by name (observation keys `<name>`, dataset keys `observation.images.<name>`).
    cameras: dict[str, SO100SimCameraConfig] = field(default_factory=_default_cameras)
    # Limits each joint's step from its present position, as on the real arm (same units as the actions).
    max_relative_target: float | dict[str, float] | None = None
    # Units of the joint values, as `so100_follower`: degrees (True) or LeRobot's legacy -100..100 range.
    use_degrees: bool = True
    # Simulated seconds per action: each send_action advances the scene by 1/control_fps. Set it to the
    # loop's --fps / --dataset.fps (30 Hz, the paper's rate, by default).
    control_fps: int = 30
    # Seed of the object's placement at every reset (on connect and between episodes); None = unseeded.
    seed: int | None = 0
    # Half-width (m) of the square the cube's start position is drawn from (0 = always the same place).
    object_position_noise_m: float = 0.03

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, camera in self.cameras.items():
            view = camera.view or name
            if view not in SCENE_VIEWS:
                raise ValueError(
                    f"--robot.cameras.{name}: the scene has no camera {view!r}; set its view to one of {SCENE_VIEWS}"
                )
            if camera.width <= 0 or camera.height <= 0:
                raise ValueError(f"--robot.cameras.{name}: width and height must be positive")
        if self.control_fps <= 0:
            raise ValueError(f"--robot.control_fps must be positive, got {self.control_fps}")
        if self.object_position_noise_m < 0:
            raise ValueError("--robot.object_position_noise_m must be >= 0")
