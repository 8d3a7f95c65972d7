"""Set up LIBERO-Elegant scenes by hand: put objects at chosen poses (MuJoCo state), then let physics run.

Used by the verdict tests to build scenarios with known ground truth: a bottle released 5 cm above the basket,
a book set down 2 cm off the shelf's centre, a basket shoved 5 cm. The robot stays where it is (its hand is
above the table, away from the placements), so only the placed object moves.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from lerobot_jiti.envs.libero_elegant.constraints import object_centre, target_centre
from lerobot_jiti.envs.libero_elegant.scene import body_position, body_rotation, model_of

#: Action that holds the arm still with the gripper open.
HOLD_STILL = np.array([0, 0, 0, 0, 0, 0, -1.0])


def _rotation_about(axis: str, degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def rotated(scene: "Scene", name: str, axis: str, degrees: float) -> np.ndarray:
    """The object's current world orientation turned by `degrees` about the world axis `axis` ("x", "y", "z")."""
    return _rotation_about(axis, degrees) @ body_rotation(scene.inner, name)


def rotation_about_axis(axis: np.ndarray, radians: float) -> np.ndarray:
    """The rotation (3, 3) by `radians` about the unit vector `axis` (Rodrigues' formula)."""
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(radians) * skew + (1 - np.cos(radians)) * skew @ skew


def laid_flat(scene: "Scene", name: str, turn_degrees: float = 0.0) -> np.ndarray:
    """The object's orientation tipped over onto its broadest face (its thinnest body axis turned to vertical
    about a horizontal axis), then turned `turn_degrees` about the vertical."""
    from lerobot_jiti.envs.libero_elegant.constraints import body_axes_by_extent

    rotation = body_rotation(scene.inner, name)
    thin = rotation[:, body_axes_by_extent(scene.inner, name)[0]]
    axis = np.cross(thin, [0.0, 0.0, 1.0])
    angle = np.arcsin(np.clip(np.linalg.norm(axis), -1.0, 1.0))
    if thin[2] < 0:
        angle = np.pi - angle
    tip = rotation_about_axis(axis / np.linalg.norm(axis), angle)
    return _rotation_about("z", turn_degrees) @ tip @ rotation


class Scene:
    """Hand placement of objects in one LIBERO-Elegant env (call after `env.reset()`, which may rebuild the sim)."""

    def __init__(self, env: Any):
        self.env = env

    @property
    def inner(self) -> Any:
        return self.env._env.env

    def place(self, name: str, centre: np.ndarray, rotation: np.ndarray | None = None) -> None:
        """Put the object's centre of mass at `centre` with world orientation `rotation`, at rest."""
        inner = self.inner
        model, data = inner.sim.model._model, inner.sim.data._data
        rotation = body_rotation(inner, name) if rotation is None else rotation
        offset = object_centre(inner, name) - body_position(inner, name)
        local_offset = body_rotation(inner, name).T @ offset
        joint = model.joint(model_of(inner, name).joints[0])
        qpos, dof = joint.qposadr[0], joint.dofadr[0]
        quaternion = np.zeros(4)
        mujoco.mju_mat2Quat(quaternion, rotation.reshape(-1))
        data.qpos[qpos : qpos + 3] = centre - rotation @ local_offset
        data.qpos[qpos + 3 : qpos + 7] = quaternion
        data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(model, data)

    def centre(self, name: str) -> np.ndarray:
        return object_centre(self.inner, name)

    def target(self, name: str) -> np.ndarray:
        """Centre of a placement target (region or object)."""
        return target_centre(self.inner.object_states_dict[name])

    def run(self, steps: int, until_done: bool = True) -> dict:
        """Step with the arm held still; returns the last `info` (stops at termination unless told not to)."""
        info: dict = {}
        for _ in range(steps):
            _, _, terminated, truncated, info = self.env.step(HOLD_STILL)
            if until_done and (terminated or truncated):
                break
        return info

    def resting_centre(self, name: str, above: np.ndarray, rotation: np.ndarray | None = None, steps: int = 60) -> np.ndarray:
        """Where the object's centre comes to rest when set down gently at `above` (measured, then undone)."""
        state = self.inner.sim.get_state().flatten()
        self.place(name, above, rotation)
        for _ in range(steps):
            self.inner.step(HOLD_STILL)
        rest = self.centre(name)
        self.inner.sim.set_state_from_flattened(state)
        self.inner.sim.forward()
        self.env.monitor.fall_probe.take()  # the trial fall is not part of the scenario
        return rest
