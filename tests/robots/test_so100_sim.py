"""`so100_sim` behaves like `so100_follower` where a checkpoint can tell: features, units, safety limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_jiti.robots.so100_sim import SO100Sim, SO100SimCameraConfig, SO100SimConfig
from lerobot_jiti.robots.so100_sim.so100_sim import MOTORS
from lerobot_jiti.testing.fake_so100 import fake_so100_hardware

CAMERAS = {"front": SO100SimCameraConfig(width=64, height=48), "wrist": SO100SimCameraConfig(64, 48, view="wrist")}


@pytest.fixture
def robot():
    robot = SO100Sim(SO100SimConfig(cameras=CAMERAS, control_fps=30))
    robot.connect()
    yield robot
    robot.disconnect()


def test_features_are_those_of_so100_follower(tmp_path):
    from lerobot.cameras.opencv import OpenCVCameraConfig
    from lerobot.robots.so_follower import SO100Follower, SO100FollowerConfig
    from lerobot.robots.utils import make_robot_from_config

    real_cameras = {name: OpenCVCameraConfig(index_or_path=i, width=64, height=48, fps=30)
                    for i, name in enumerate(CAMERAS)}
    with fake_so100_hardware():
        real = SO100Follower(SO100FollowerConfig(port="/dev/null", cameras=real_cameras, calibration_dir=tmp_path))
    sim = make_robot_from_config(SO100SimConfig(cameras=CAMERAS))  # LeRobot's own factory finds the class
    assert isinstance(sim, SO100Sim)
    assert sim.observation_features == real.observation_features
    assert sim.action_features == real.action_features
    assert tuple(real.bus.motors) == MOTORS


def test_joints_track_goals_in_degrees_and_gripper_percent(robot):
    goal = {"shoulder_pan.pos": 20.0, "shoulder_lift.pos": -15.0, "elbow_flex.pos": 10.0,
            "wrist_flex.pos": 5.0, "wrist_roll.pos": 30.0, "gripper.pos": 70.0}
    for _ in range(30):  # one simulated second at 30 Hz
        sent = robot.send_action(goal)
    assert sent == goal
    observation = robot.get_observation()
    for key, value in goal.items():
        assert observation[key] == pytest.approx(value, abs=2.5), key
    assert observation["front"].shape == (48, 64, 3) and observation["front"].dtype == np.uint8
    assert observation["wrist"].std() > 5  # a rendered scene, not a blank image


def test_legacy_range_units_map_the_joint_range():
    robot = SO100Sim(SO100SimConfig(cameras={}, use_degrees=False))
    robot.connect()
    low, high = robot._ranges["elbow_flex"]
    assert robot._to_joint("elbow_flex", -100.0) == pytest.approx(low)
    assert robot._to_joint("elbow_flex", 100.0) == pytest.approx(high)
    assert robot._from_joint("elbow_flex", robot._to_joint("elbow_flex", 37.0)) == pytest.approx(37.0)
    robot.disconnect()


def test_max_relative_target_caps_each_step_like_the_real_arm():
    robot = SO100Sim(SO100SimConfig(cameras={}, max_relative_target=5.0))
    robot.connect()
    present = {k: v for k, v in robot.get_observation().items()}
    sent = robot.send_action({**{f"{m}.pos": 0.0 for m in MOTORS}, "shoulder_pan.pos": 60.0})
    assert sent["shoulder_pan.pos"] == pytest.approx(present["shoulder_pan.pos"] + 5.0)
    assert robot.get_observation()["shoulder_pan.pos"] < 6.0
    robot.disconnect()


def test_bad_actions_and_settings_are_refused(robot):
    with pytest.raises(ValueError, match="non-finite goal"):
        robot.send_action({"shoulder_pan.pos": math.nan})
    with pytest.raises(ValueError, match="unknown motors"):
        robot.send_action({"elbow.pos": 1.0})
    with pytest.raises(ValueError, match="the scene has no camera 'side'"):
        SO100SimConfig(cameras={"side": SO100SimCameraConfig()})


def test_reset_places_the_cube_from_the_seed():
    def cube_after_connect(seed):
        robot = SO100Sim(SO100SimConfig(cameras={}, seed=seed))
        robot.connect()
        position = robot.data.body("cube").xpos.copy()
        robot.disconnect()
        return position

    first, again, other = cube_after_connect(3), cube_after_connect(3), cube_after_connect(4)
    np.testing.assert_allclose(first, again)
    assert np.linalg.norm(first[:2] - other[:2]) > 1e-3
    assert first[2] == pytest.approx(0.014, abs=2e-3)  # resting on the table
