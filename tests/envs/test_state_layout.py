"""The state-only environment state's layout (`tasks.py`): named slices that tile it without gap or overlap,
in the order the README and the trained bases read it."""

from __future__ import annotations

from lerobot_jiti.envs.libero_elegant import tasks


def test_named_slices_tile_the_environment_state_in_order():
    slices = [tasks.OBJECT_POSITION_SLICE, tasks.OBJECT_QUAT_SLICE, tasks.TARGET_CENTRE_SLICE]
    for i in range(tasks.MAX_NEIGHBOURS):
        slices += [tasks.neighbour_position_slice(i), tasks.neighbour_quat_slice(i)]
    slices += [tasks.HAND_TO_OBJECT_SLICE, tasks.OBJECT_TO_TARGET_SLICE]
    assert [s.start for s in slices] == [0] + [s.stop for s in slices[:-1]]  # contiguous, in this order
    assert [s.stop - s.start for s in slices[:3]] == [3, 4, 3]
    assert slices[-1].stop == tasks.ENV_STATE_DIM == 51
    assert tasks.neighbour_position_slice(0) == slice(10, 13) and tasks.neighbour_quat_slice(4) == slice(41, 45)
