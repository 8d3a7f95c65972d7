"""`EpisodeOutcome`: the failure mode of a timed-out episode, from hand, finger and object positions alone."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_jiti.envs.libero_elegant.outcome import CLOSED_EMPTY_M, TAKEN_LIFT_M, EpisodeOutcome

START = np.array([0.1, 0.2, 0.9])
OPEN = 0.08


def run(outcome: EpisodeOutcome, steps: list[tuple[np.ndarray, float, np.ndarray]]) -> EpisodeOutcome:
    outcome.reset(START)
    for hand, fingers, obj in steps:
        outcome.update(hand, fingers, obj)
    return outcome


def moving_hand(n: int, step_m: float = 0.005) -> list[np.ndarray]:
    return [START + np.array([0.0, 0.0, 0.2 - step_m * i]) for i in range(n)]


def test_fingers_closed_beside_an_untouched_object_is_a_missed_grasp():
    hands = moving_hand(30)
    steps = [(h, OPEN if i < 20 else CLOSED_EMPTY_M / 3, START) for i, h in enumerate(hands)]
    summary = run(EpisodeOutcome(pushed=False), steps).summary(task_success=False, grasped_at_end=False)
    assert summary["failure_mode"] == "missed_grasp" and summary["closed_empty_steps"] == 10


def test_an_object_never_lifted_with_open_fingers_was_not_taken():
    steps = [(h, OPEN, START + [0.01, 0.0, 0.005]) for h in moving_hand(30)]  # nudged, not lifted
    summary = run(EpisodeOutcome(pushed=False), steps).summary(task_success=False, grasped_at_end=False)
    assert summary["failure_mode"] == "not_taken" and summary["object_lift_max_m"] == pytest.approx(0.005)


def test_lifted_and_still_held_at_the_limit_then_frozen():
    lifted = START + [0.0, 0.0, 2 * TAKEN_LIFT_M]
    hold = START + [0.0, 0.0, 0.05]
    steps = [(h, 0.03, START) for h in moving_hand(10)]
    steps += [(hold + [0.0, 0.0, 1e-4 * (i % 2)], 0.03, lifted) for i in range(45)]  # sub-threshold jitter
    summary = run(EpisodeOutcome(pushed=False), steps).summary(task_success=False, grasped_at_end=True)
    assert summary["failure_mode"] == "held_at_time_limit"
    assert summary["still_steps_at_end"] == 44  # the first of the 45 hold steps jumps there: moving


def test_lifted_then_let_go_is_left_off_goal_and_a_moving_hand_is_not_still():
    lifted = START + [0.0, 0.0, 2 * TAKEN_LIFT_M]
    steps = [(h, 0.03, lifted) for h in moving_hand(10)] + [(h, OPEN, START) for h in moving_hand(10)]
    summary = run(EpisodeOutcome(pushed=False), steps).summary(task_success=False, grasped_at_end=False)
    assert summary["failure_mode"] == "left_off_goal" and summary["still_steps_at_end"] == 0


def test_a_pushed_object_counts_as_taken_once_moved_across_the_table():
    pushed = START + [0.05, 0.0, 0.0]
    summary = run(EpisodeOutcome(pushed=True), [(h, OPEN, pushed) for h in moving_hand(5)]).summary(
        task_success=False, grasped_at_end=False)
    assert summary["failure_mode"] == "left_off_goal" and summary["object_move_max_m"] == pytest.approx(0.05)
    closed = CLOSED_EMPTY_M / 3  # a push's hand pushes with its fingers closed: not a missed grasp
    never = run(EpisodeOutcome(pushed=True), [(h, closed, START) for h in moving_hand(5)]).summary(False, False)
    assert never["failure_mode"] == "not_taken" and never["closed_empty_steps"] == 0


def test_a_success_has_no_failure_mode_and_update_before_reset_is_refused():
    summary = run(EpisodeOutcome(pushed=False), [(h, OPEN, START) for h in moving_hand(3)]).summary(True, False)
    assert summary["failure_mode"] is None
    with pytest.raises(RuntimeError, match="before reset"):
        EpisodeOutcome(pushed=False).update(START, OPEN, START)
