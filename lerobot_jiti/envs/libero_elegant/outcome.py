"""What happened in an episode that ran out of time: the failure mode `lerobot-jiti-report` counts per task.

LIBERO-Elegant episodes end on task success or at the step limit, so every task failure is a time-out, and
lerobot-eval's success flag says nothing about why. Before choosing a lever for a weak policy (more data,
recovery demonstrations, a wider network...) one wants to know whether it never took the object, closed its
fingers beside it, froze holding it, or let it go short of the goal. `EpisodeOutcome` follows three cheap
quantities per step (hand position, finger opening, the manipulated object's position) and classifies:

- `missed_grasp`: the object was never taken and the fingers closed on nothing at least once (closer than
  `CLOSED_EMPTY_M`: closed on nothing they stop ~1 mm apart, and every grip the tasks need is wider, the bowl's
  rim the thinnest at ~3.7 mm);
- `not_taken`: never taken, the fingers never closed on nothing (the hand hovered or wandered; for a push task,
  whose hand pushes with its fingers closed, every failure to move the object);
- `held_at_time_limit`: taken and still grasped when time ran out (stuck carrying or placing it);
- `left_off_goal`: taken, then let go (or pushed) somewhere that does not meet the goal.

"Taken" is lifted `TAKEN_LIFT_M` above its start for pick-and-place tasks, moved `TAKEN_MOVE_M` across the table
for push tasks. Independently, `still_steps_at_end` counts the final steps in which the hand moved less than
`STILL_STEP_M`: a policy frozen in a state where its demonstrator waited on something it cannot see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TAKEN_LIFT_M = 0.02  # a grasped object counts as taken once lifted this far above where it started
TAKEN_MOVE_M = 0.02  # a pushed object counts as taken once moved this far across the table
CLOSED_EMPTY_M = 0.002  # fingers closer than this hold nothing (Panda: 8 cm apart open, ~1 mm closed on nothing)
STILL_STEP_M = 0.0005  # the hand moved less than this in a step: still (the demonstrator's slowest motion is ~0.5 mm)
FAILURE_MODES = ("missed_grasp", "not_taken", "held_at_time_limit", "left_off_goal")


@dataclass
class EpisodeOutcome:
    """Per-step record of one episode, reduced to the figures `summary` reports.

    Args:
        pushed: the task moves its object by pushing (no holder): "taken" then means moved, not lifted.
    """

    pushed: bool
    _start: np.ndarray | None = None
    _previous_hand: np.ndarray | None = None
    _lift_max: float = 0.0
    _move_max: float = 0.0
    _closed_empty_steps: int = 0
    _still_steps: int = 0
    _finger_opening: float = float("nan")

    def reset(self, object_position: np.ndarray) -> None:
        """Start a new episode with the object at `object_position` (3,), world frame, metres."""
        self._start = np.asarray(object_position, dtype=float).copy()
        self._previous_hand = None
        self._lift_max = self._move_max = 0.0
        self._closed_empty_steps = self._still_steps = 0
        self._finger_opening = float("nan")

    def update(self, hand_position: np.ndarray, finger_opening: float, object_position: np.ndarray) -> None:
        """Record one step: the hand's position (3,), how far apart the fingers are (m), the object's position (3,)."""
        if self._start is None:
            raise RuntimeError("EpisodeOutcome.update before reset: call reset(object_position) at episode start")
        hand = np.asarray(hand_position, dtype=float)
        offset = np.asarray(object_position, dtype=float) - self._start
        self._lift_max = max(self._lift_max, float(offset[2]))
        self._move_max = max(self._move_max, float(np.linalg.norm(offset[:2])))
        if self._previous_hand is not None:
            still = float(np.linalg.norm(hand - self._previous_hand)) < STILL_STEP_M
            self._still_steps = self._still_steps + 1 if still else 0
        self._previous_hand = hand
        self._finger_opening = float(finger_opening)
        taken = self._taken()
        if not taken and not self.pushed and finger_opening < CLOSED_EMPTY_M:  # a push closes the fingers anyway
            self._closed_empty_steps += 1

    def _taken(self) -> bool:
        return self._move_max >= TAKEN_MOVE_M if self.pushed else self._lift_max >= TAKEN_LIFT_M

    def summary(self, task_success: bool, grasped_at_end: bool) -> dict:
        """The episode's figures; `failure_mode` (one of `FAILURE_MODES`) only for a task failure, else None.

        Args:
            task_success: the task's own verdict at the episode's end.
            grasped_at_end: both fingers touch the object at the last step.
        """
        taken = self._taken()
        if task_success:
            mode = None
        elif not taken:
            mode = "missed_grasp" if self._closed_empty_steps else "not_taken"
        else:
            mode = "held_at_time_limit" if grasped_at_end and not self.pushed else "left_off_goal"
        return {
            "failure_mode": mode,
            "object_lift_max_m": round(self._lift_max, 4),
            "object_move_max_m": round(self._move_max, 4),
            "closed_empty_steps": self._closed_empty_steps,
            "still_steps_at_end": self._still_steps,
            "finger_opening_end_m": round(self._finger_opening, 4),
            "grasped_at_end": bool(grasped_at_end),
        }
