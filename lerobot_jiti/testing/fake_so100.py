"""Fake SO-100 hardware for running LeRobot's unchanged `lerobot-record` / `lerobot-rollout` without an arm.

`fake_so100_hardware()` patches, in-process, the Feetech bus of LeRobot's `so100_follower` and `so100_leader`
and the follower's camera factory (as LeRobot's own tests do with their mocks):

- follower buses are ideal position servos: `Present_Position` is the last `Goal_Position` written (every
  write is kept in `goal_writes`, so a test can see what reached the motors);
- leader buses replay a scripted trajectory (`leader_script(read_index) -> {motor: position}`), like a
  person moving the leader arm;
- cameras return a deterministic image per read.

Everything LeRobot asks of a bus that has no effect here (torque, PID gains, operating mode) is accepted
and recorded in `writes`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from unittest import mock

import numpy as np

LeaderScript = Callable[[int], dict[str, float]]


class FakeFeetechBus:
    """Stands in for `lerobot.motors.feetech.FeetechMotorsBus` (see the module docstring)."""

    def __init__(self, port: str, motors: dict, calibration: dict | None = None, *, registry: FakeHardware):
        self.port = port
        self.motors = motors
        self.calibration = calibration or {}
        self.is_connected = False
        self.positions = dict.fromkeys(motors, 0.0)
        self.goal_writes: list[dict[str, float]] = []
        self.writes: list[tuple[str, str, float]] = []
        self.reads = 0
        self._script = registry.leader_scripts.get(port)
        registry.buses.append(self)

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, handshake: bool = True) -> None:
        self.is_connected = True

    def disconnect(self, disable_torque: bool = True) -> None:
        self.is_connected = False

    def write_calibration(self, calibration: dict, cache: bool = True) -> None:
        self.calibration = calibration

    @contextlib.contextmanager
    def torque_disabled(self, motors=None):
        yield

    def disable_torque(self, motors=None, num_retry: int = 0) -> None:
        self.writes.append(("Torque_Enable", "*", 0))

    def enable_torque(self, motors=None, num_retry: int = 0) -> None:
        self.writes.append(("Torque_Enable", "*", 1))

    def configure_motors(self, *args, **kwargs) -> None:
        """Nothing to configure on a fake servo."""

    def write(self, data_name: str, motor: str, value, **kwargs) -> None:
        self.writes.append((data_name, motor, value))

    def sync_read(self, data_name: str, motors=None, **kwargs) -> dict[str, float]:
        if data_name != "Present_Position":
            return dict.fromkeys(self.motors, 0)
        if self._script is not None:
            self.positions = {m: float(v) for m, v in self._script(self.reads).items()}
        self.reads += 1
        return dict(self.positions)

    def read(self, data_name: str, motor: str, **kwargs) -> float:
        return self.sync_read(data_name)[motor]

    def sync_write(self, data_name: str, values: dict[str, float], **kwargs) -> None:
        if data_name == "Goal_Position":
            self.goal_writes.append({m: float(v) for m, v in values.items()})
            self.positions.update(self.goal_writes[-1])
        else:
            self.writes.extend((data_name, m, v) for m, v in values.items())


class FakeCamera:
    """A camera with the configured size; frame k is a colour gradient shifted by k (deterministic)."""

    def __init__(self, config):
        self.width, self.height, self.fps = config.width, config.height, config.fps
        self.is_connected = False
        self.frames = 0

    def connect(self, warmup: bool = True) -> None:
        self.is_connected = True

    def disconnect(self) -> None:
        self.is_connected = False

    def read_latest(self, *args, **kwargs) -> np.ndarray:
        self.frames += 1
        x = np.arange(self.width, dtype=np.uint16)[None, :, None]
        y = np.arange(self.height, dtype=np.uint16)[:, None, None]
        channels = np.array([0, 85, 170], dtype=np.uint16)[None, None, :]
        return ((x + y + channels + 3 * self.frames) % 256).astype(np.uint8)

    read = async_read = read_latest


@dataclass
class FakeHardware:
    """What the patched hardware saw: every bus created (follower and leader) and every camera."""

    leader_scripts: dict[str, LeaderScript] = field(default_factory=dict)
    buses: list[FakeFeetechBus] = field(default_factory=list)
    cameras: list[FakeCamera] = field(default_factory=list)

    def bus(self, port: str) -> FakeFeetechBus:
        matches = [b for b in self.buses if b.port == port]
        if not matches:
            raise KeyError(f"no bus was opened on {port!r} (opened: {[b.port for b in self.buses]})")
        return matches[-1]


@contextlib.contextmanager
def fake_so100_hardware(leader_scripts: dict[str, LeaderScript] | None = None) -> Iterator[FakeHardware]:
    """Patch LeRobot's SO-100 follower/leader buses and the follower's cameras for the duration of the block.

    Args:
        leader_scripts: port -> trajectory for leader arms opened on that port.
    """
    hardware = FakeHardware(leader_scripts=dict(leader_scripts or {}))

    def make_bus(*args, **kwargs):
        return FakeFeetechBus(*args, registry=hardware, **kwargs)

    def make_cameras(configs: dict) -> dict[str, FakeCamera]:
        cameras = {name: FakeCamera(config) for name, config in configs.items()}
        hardware.cameras.extend(cameras.values())
        return cameras

    with mock.patch("lerobot.robots.so_follower.so_follower.FeetechMotorsBus", make_bus), \
            mock.patch("lerobot.robots.so_follower.so_follower.make_cameras_from_configs", make_cameras), \
            mock.patch("lerobot.teleoperators.so_leader.so_leader.FeetechMotorsBus", make_bus):
        yield hardware
