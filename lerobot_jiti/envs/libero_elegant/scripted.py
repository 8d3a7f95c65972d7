"""A scripted pick-and-place demonstrator for LIBERO-Elegant, with one quality style per episode.

OSC delta-pose control from the simulator's object poses (a proportional controller through way-points):
above the object, descend, close, lift, carry over the target, lower onto the holder, open, retreat.
Styles deliberately break one implicit constraint each, so the monitors can be checked against ground truth
(and, later, mixed-quality datasets collected):

    elegant            every constraint kept
    premature_release  opens high above the holder: the object drops (task sequence)
    off_centre         places it `OFF_CENTRE_M` from the target centre, still inside (target pose)
    misaligned         turns the wrist while carrying: the object lands turned about the vertical (pose alignment);
                       not for objects that look the same turned (cans: a turned can is aligned, and tipping one
                       with the wrist makes it slip out of the fingers, a drop instead)
    collision          carries it low, through a neighbour (collision-free)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lerobot_jiti.envs.libero_elegant.constraints import object_centre, target_centre
from lerobot_jiti.envs.libero_elegant.scene import (
    body_position,
    contact_map,
    contacts_of,
    is_grasping,
    touches,
    touches_robot,
)
from lerobot_jiti.envs.libero_elegant.tasks import ElegantTask, is_turn_symmetric

STYLES = ("elegant", "premature_release", "off_centre", "misaligned", "collision")
OFF_CENTRE_M = 0.045
CARRY_HEIGHT_M = 0.35
MISALIGN_YAW_RATE, MISALIGN_STEPS = 0.8, 30  # wrist rotation action and duration of the misaligned style
GRASP_HEIGHT_M = 0.03  # hand height above the object's centre when closing
GAIN = 12.0  # action units per metre of position error (1 unit ~ 1 cm per step at full scale)


def styles_for(task: ElegantTask) -> tuple[str, ...]:
    """The styles the demonstrator can show on `task` (each one breaks its constraint there)."""
    if is_turn_symmetric(task.manipulated):
        return tuple(style for style in STYLES if style != "misaligned")
    return STYLES


@dataclass
class PickPlaceScript:
    """Produces one action per step for a pick-and-place task of the libero_elegant env.

    Args:
        env: the `LiberoElegantEnv` (its `elegant_task` names the object, holder and target).
        style: one of `STYLES`.
        noise: standard deviation of Gaussian noise added to the translation actions.
        rng: random generator for the noise.
    """

    env: Any
    style: str = "elegant"
    noise: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def __post_init__(self) -> None:
        valid = styles_for(self.env.elegant_task)
        if self.style not in valid:
            raise ValueError(f"style {self.style!r} is not one the demonstrator shows on {self.env.elegant_task.name}; "
                             f"valid: {', '.join(valid)}")
        self.phase = "above"
        self.counter = 0
        self._heights: list[float] = []
        self._point: np.ndarray | None = None

    @property
    def _sim(self) -> Any:
        return self.env._env.env

    def _eef(self) -> np.ndarray:
        return np.array(self._sim.robots[0].controller.ee_pos)

    def _move(self, target: np.ndarray, gripper: float, rotation: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        error = target - self._eef()
        action = np.zeros(7)
        action[:3] = np.clip(GAIN * error, -1.0, 1.0) + self.rng.normal(0.0, self.noise, 3)
        if rotation is not None:
            action[3:6] = rotation
        action[6] = gripper
        return np.clip(action, -1.0, 1.0), float(np.linalg.norm(error))

    def _placement_point(self) -> np.ndarray:
        """Where the hand goes so that the object's geometric centre lands on the target's centre (plus the
        off-centre style's offset). Fixed once carrying starts, from how the object hangs in the hand then."""
        if self._point is not None:
            return self._point
        task = self.env.elegant_task
        centre = target_centre(self._sim.object_states_dict[task.target])
        if self.style == "off_centre":
            centre = centre + np.array([OFF_CENTRE_M, 0.0, 0.0])
        hand_to_object = object_centre(self._sim, task.manipulated) - self._eef()
        self._point = centre - np.array([hand_to_object[0], hand_to_object[1], 0.0])
        return self._point

    def act(self) -> np.ndarray:
        task = self.env.elegant_task
        sim = self._sim
        obj = body_position(sim, task.manipulated)
        self.counter += 1
        if self.phase == "above":
            action, err = self._move(obj + np.array([0, 0, 0.12]), -1.0)
            if err < 0.01 or self.counter > 80:
                self.phase, self.counter = "descend", 0
        elif self.phase == "descend":
            action, err = self._move(obj + np.array([0, 0, GRASP_HEIGHT_M]), -1.0)
            if err < 0.006 or self.counter > 60:
                self.phase, self.counter = "close", 0
        elif self.phase == "close":
            action, _ = self._move(self._eef(), 1.0)
            if self.counter >= 15:
                self.phase, self.counter = "lift", 0
        elif self.phase == "lift":
            lift = self._eef().copy()
            lift[2] = CARRY_HEIGHT_M
            action, err = self._move(lift, 1.0)
            if err < 0.02 or self.counter > 60:
                self.phase, self.counter = ("detour" if self.style == "collision" else "carry"), 0
        elif self.phase == "detour":  # low pass through the first neighbour
            neighbour = body_position(sim, task.neighbours[0])
            action, err = self._move(neighbour + np.array([0, 0, 0.04]), 1.0)
            if err < 0.02 or self.counter > 80:
                self.phase, self.counter = "carry", 0
        elif self.phase == "carry":
            point = self._placement_point()
            goal = np.array([point[0], point[1], CARRY_HEIGHT_M])
            twisting = self.style == "misaligned" and self.counter <= MISALIGN_STEPS
            rotation = np.array([0.0, 0.0, MISALIGN_YAW_RATE]) if twisting else None
            action, err = self._move(goal, 1.0, rotation)
            if (err < 0.01 and (rotation is None)) or self.counter > 120:
                self.phase, self.counter = ("open" if self.style == "premature_release" else "lower"), 0
        elif self.phase == "lower":  # slowly down until the object rests on the holder (the hand stalls)
            point = self._placement_point()
            action, _ = self._move(np.array([point[0], point[1], point[2] - 0.10]), 1.0)
            action[:3] = np.clip(action[:3], -0.3, 0.3)
            self._heights.append(self._eef()[2])
            stalled = len(self._heights) > 6 and self._heights[-7] - self._heights[-1] < 0.002
            # Resting: the object sits on the holder, or the hand itself is stopped by the holder (a short
            # object such as the alphabet soup can hangs below a hand that meets the basket's rim first).
            contacts = contact_map(sim)  # one pass over MuJoCo's contacts for both checks
            on_holder = task.holder is not None and (
                touches(sim, task.manipulated, task.holder, contacts)
                or touches_robot(contacts_of(sim, task.holder, contacts))
            )
            resting = on_holder and stalled
            if resting or self.counter > 150:
                self.phase, self.counter = "open", 0
        elif self.phase == "open":
            action, _ = self._move(self._eef(), -1.0)
            if self.counter >= 12 and not is_grasping(sim, task.manipulated):
                self.phase, self.counter = "retreat", 0
        else:  # retreat
            up = self._eef().copy()
            up[2] = CARRY_HEIGHT_M
            action, _ = self._move(up, -1.0)
        return action
