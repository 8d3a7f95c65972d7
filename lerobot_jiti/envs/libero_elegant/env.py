"""The LIBERO-Elegant gym environment: LeRobot's LiberoEnv on an extended BDDL, with ITC monitors.

Success semantics (the fix for LIBERO's mid-air success): the task's own LIBERO goal counts only once the
manipulated object is free of the robot and the whole scene has settled (every movable object still over
`tolerances.SETTLE_WINDOW_STEPS`), and then only if the goal, the settled scene and the elegance verdict stay
unchanged for `tolerances.HOLD_STEPS` more steps. Elegant success = task success AND no constraint violated over
the whole trajectory (temporal monitors) AND the extended goal's ITC predicates hold at the end of that hold.
The episode terminates at task success; `info` then carries

    is_success        elegant success (or task success with success_metric="task"): lerobot-eval's pc_success
    task_success      LIBERO's goal, released and settled
    elegant_success   task success and every criterion
    itc_<criterion>   one flag per criterion (task_sequence, target_pose, pose_alignment, collision_free)
    violations        [{criterion, check, step, value, tolerance, detail}, ...] in the order they happened

and the per-episode line written to `stats_dir` adds `outcome` (`outcome.py`): for a task failure (always a time-out)
what happened to the object (missed grasp, not taken, held at the time limit, left off the goal) and how long the
hand had been still.

Observation types: "pixels_agent_pos" (LeRobot's LIBERO layout: two cameras + robot state, turned into the
8-D `observation.state` by LeRobot's LIBERO processor, so LIBERO checkpoints of SmolVLA / pi0.5 run as is) and
"state" (no rendering at all): `agent_pos` = the same 8-D state, `environment_state` = the manipulated
object's pose, its target's centre, the neighbours' poses (zero-padded to `MAX_NEIGHBOURS`), then the
hand-to-object and object-to-target offsets (51-D, layout in `tasks.py`).

Scenes are a function of the init state: LIBERO's init states hold the movable objects' joints only, while its
reset places the fixtures (stove, cabinet, caddy...) anew from numpy's global generator, so the same init
state gave a stove up to ~1 cm elsewhere on every reset (LeRobot reseeds that generator with the reset's seed,
or with fresh entropy for `seed=None`). `reset` draws the placement from a seed of the task and init state
instead, leaving numpy's global generator as it found it; the reset's `seed` seeds the env's own `np_random`.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_jiti.envs.libero_elegant.setup import ensure_libero

ensure_libero()  # before LeRobot's LIBERO module imports libero.libero (also in forkserver workers)

from lerobot.envs.libero import LiberoEnv  # noqa: E402
from libero.libero import benchmark  # noqa: E402

from lerobot_jiti.envs.libero_elegant.configuration import SUCCESS_METRICS  # noqa: E402
from lerobot_jiti.envs.libero_elegant.constraints import (  # noqa: E402
    CRITERIA,
    PREDICATE_CRITERION,
    ElegancyMonitor,
    Violation,
    register_predicates,
)
from lerobot_jiti.envs.libero_elegant.outcome import EpisodeOutcome  # noqa: E402
from lerobot_jiti.envs.libero_elegant.scene import body_position, is_grasping  # noqa: E402
from lerobot_jiti.envs.libero_elegant.tasks import (  # noqa: E402
    ENV_STATE_DIM,
    HAND_TO_OBJECT_SLICE,
    MAX_NEIGHBOURS,
    OBJECT_POSITION_SLICE,
    OBJECT_QUAT_SLICE,
    OBJECT_TO_TARGET_SLICE,
    STATE_DIM,
    TARGET_CENTRE_SLICE,
    neighbour_position_slice,
    neighbour_quat_slice,
    ElegantTask,
    get_task,
)
from lerobot_jiti.envs.libero_elegant.tolerances import HOLD_STEPS  # noqa: E402

register_predicates()

EPISODES_FILE = "libero_elegant_episodes.jsonl"
ACTION_DIM = 7  # OSC delta pose: dx, dy, dz, droll, dpitch, dyaw, gripper (-1 open, +1 close)
SCHEMATIC_SIZE, SCHEMATIC_HALF_EXTENT_M = 128, 0.6  # top-down view of the state-only type: pixels, metres


class LiberoElegantEnv(LiberoEnv):
    """One LIBERO-Elegant task; see the module docstring.

    Args:
        task_name: a key of `tasks.TASKS` ("T-0", ..., "G-milk", ...); other names are refused with the list.
        obs_type: "pixels_agent_pos" or "state".
        success_metric: what `info["is_success"]` reports: "elegant" or "task".
        constraint_monitors: run the ITC monitors (False only to measure their overhead; then elegant
            success is not judged and equals task success).
        episode_length: steps before truncation (default: the task's `max_steps`).
        stats_dir: folder where one JSON line per finished episode is appended to
            `libero_elegant_episodes.jsonl` (read by `lerobot-jiti-report`); None writes nothing.
        **kwargs: LeRobot LiberoEnv arguments (episode_index, n_envs, observation size, cameras, ...).
    """

    def __init__(
        self,
        task_name: str,
        obs_type: str = "pixels_agent_pos",
        success_metric: str = "elegant",
        constraint_monitors: bool = True,
        episode_length: int | None = None,
        stats_dir: str | None = None,
        **kwargs: Any,
    ):
        ensure_libero()
        register_predicates()
        if success_metric not in SUCCESS_METRICS:
            raise ValueError(f"success_metric must be one of {SUCCESS_METRICS}, got {success_metric!r}")
        task: ElegantTask = get_task(task_name)
        suite = benchmark.get_benchmark_dict()[task.suite]()
        state_only = obs_type == "state"
        super().__init__(
            task_suite=suite,
            task_id=task.index,
            task_suite_name=task.suite,
            obs_type="pixels_agent_pos" if state_only else obs_type,
            episode_length=episode_length or task.max_steps,
            **kwargs,
        )
        self.obs_type = obs_type
        self.elegant_task = task
        self._task_bddl_file = str(task.bddl_file)
        self.success_metric = success_metric
        self.constraint_monitors = constraint_monitors
        self.monitor = ElegancyMonitor(task)
        self.outcome = EpisodeOutcome(pushed=task.holder is None)  # why a task failure failed, for the report
        self._goal_states: list[list[str]] = []
        self._itc_states: list[list[str]] = []
        self._judged = False
        self._hold: tuple[int, list[Violation]] | None = None  # (steps held, the verdict held) once settled
        self._closed = False
        self._steps = 0
        self._episode_init_state = self.init_state_id
        self.stats_dir = stats_dir
        if state_only:
            self.observation_space = spaces.Dict(
                {
                    "agent_pos": spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float64),
                    "environment_state": spaces.Box(-np.inf, np.inf, (ENV_STATE_DIM,), np.float64),
                }
            )

    # --- simulator -------------------------------------------------------------------------------------
    def _ensure_env(self) -> None:
        if self._env is not None:
            return
        if self.obs_type != "state":
            super()._ensure_env()
        else:
            from libero.libero.envs.env_wrapper import ControlEnv

            env = ControlEnv(
                bddl_file_name=self._task_bddl_file,
                control_freq=self.control_freq,
                has_renderer=False,
                has_offscreen_renderer=False,
                use_camera_obs=False,
                hard_reset=self.hard_reset,
            )
            env.reset()
            self._env = env
        # LIBERO's own `check_success` (run by its step and reset) keeps only the task's goal; the ITC part of
        # the extended goal is judged by the monitor once the task succeeded and the scene settled.
        problem = self._env.env.parsed_problem
        goal = problem["goal_state"]
        self._itc_states = [state for state in goal if state[0] in PREDICATE_CRITERION]
        self._goal_states = [state for state in goal if state[0] not in PREDICATE_CRITERION]
        problem["goal_state"] = self._goal_states

    def _format_raw_obs(self, raw_obs: dict) -> dict:
        if self.obs_type != "state":
            return super()._format_raw_obs(raw_obs)
        agent_pos = robot_state_vector(raw_obs["robot0_eef_pos"], raw_obs["robot0_eef_quat"], raw_obs["robot0_gripper_qpos"])
        environment_state = self._environment_state(np.asarray(raw_obs["robot0_eef_pos"]))
        return {"agent_pos": agent_pos, "environment_state": environment_state}

    def render(self) -> np.ndarray:
        """Camera view; for the state-only type a top-down schematic (no renderer): manipulated object red,
        target green, neighbours blue, end effector black (what lerobot-eval puts in its videos)."""
        if self.obs_type != "state":
            return super().render()
        self._ensure_env()
        size, half_extent = SCHEMATIC_SIZE, SCHEMATIC_HALF_EXTENT_M
        image = np.full((size, size, 3), 235, dtype=np.uint8)
        eef = np.array(self._env.env.robots[0].controller.ee_pos)
        state = self._environment_state(eef)
        points = [(state[TARGET_CENTRE_SLICE], (40, 160, 60)), (state[OBJECT_POSITION_SLICE], (210, 40, 40)),
                  (eef, (0, 0, 0))]
        points += [(state[neighbour_position_slice(i)], (50, 80, 200))
                   for i in range(len(self.elegant_task.neighbours[:MAX_NEIGHBOURS]))]
        for position, colour in points:
            col = int((position[1] / half_extent + 1) / 2 * (size - 1))
            row = int((1 - (position[0] / half_extent + 1) / 2) * (size - 1))
            image[max(row - 3, 0) : row + 4, max(col - 3, 0) : col + 4] = colour
        return image

    def _environment_state(self, eef_position: np.ndarray) -> np.ndarray:
        """The state-only `environment_state` (layout in `tasks.py`); `eef_position` is the observation's own
        end-effector position, so the hand-to-object offset agrees exactly with `agent_pos`."""
        inner = self._env.env
        task = self.elegant_task
        state = np.zeros(ENV_STATE_DIM)
        state[OBJECT_POSITION_SLICE] = body_position(inner, task.manipulated)
        state[OBJECT_QUAT_SLICE] = _body_quat(inner, task.manipulated)
        state[TARGET_CENTRE_SLICE] = inner.object_states_dict[task.target].get_geom_state()["pos"]
        for i, name in enumerate(task.neighbours[:MAX_NEIGHBOURS]):
            state[neighbour_position_slice(i)] = body_position(inner, name)
            state[neighbour_quat_slice(i)] = _body_quat(inner, name)
        state[HAND_TO_OBJECT_SLICE] = state[OBJECT_POSITION_SLICE] - eef_position
        state[OBJECT_TO_TARGET_SLICE] = state[TARGET_CENTRE_SLICE] - state[OBJECT_POSITION_SLICE]
        return state

    # --- episode ---------------------------------------------------------------------------------------
    def reset(self, seed=None, **kwargs):
        self._refuse_if_closed("reset")
        self._ensure_env()
        known = self._init_states is not None and len(self._init_states)
        self._episode_init_state = self.init_state_id % len(self._init_states) if known else self.init_state_id
        global_numpy_state, own_generator = np.random.get_state(), self._np_random
        try:
            observation, info = super().reset(seed=self.scene_seed(self._episode_init_state), **kwargs)
        finally:
            np.random.set_state(global_numpy_state)
        self._np_random = own_generator
        if seed is not None:
            gym.Env.reset(self, seed=seed)
        self.monitor.reset(self._env.env, constraints=self.constraint_monitors)
        self.outcome.reset(body_position(self._env.env, self.elegant_task.manipulated))
        self._judged = False
        self._hold = None
        self._steps = 0
        return observation, self._info(task_success=False, elegant=False)

    def scene_seed(self, init_state: int) -> int:
        """The seed LIBERO's fixture placement draws from for `init_state` of this task (stable across processes)."""
        return zlib.crc32(f"{self.elegant_task.name}/{init_state}".encode())

    def close(self) -> None:
        """Free the simulation; the env cannot be stepped or reset afterwards (create a new one)."""
        super().close()
        self._closed = True

    def _refuse_if_closed(self, call: str) -> None:
        if self._closed:
            raise RuntimeError(
                f"{call}() on a closed LiberoElegantEnv ({self.elegant_task.name}): close() freed its simulation; "
                "create a new env instead"
            )

    def _checked_action(self, action: Any) -> np.ndarray:
        """The action as a float array, refused (with what to send instead) unless it is 7 finite numbers."""
        try:
            array = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            array = None
        if array is None or array.shape != (ACTION_DIM,):
            shape = f"a {type(action).__name__}" if array is None else f"shape {array.shape}"
            raise ValueError(
                f"LIBERO-Elegant takes one action of shape ({ACTION_DIM},) per step (dx, dy, dz, droll, dpitch, dyaw, "
                f"gripper), got {shape}; a vectorized env takes (n_envs, {ACTION_DIM})"
            )
        bad = np.flatnonzero(~np.isfinite(array))
        if bad.size:
            raise ValueError(
                f"action has non-finite entries at indices {bad.tolist()} ({array.tolist()}); MuJoCo would silently "
                "zero the control. Check the policy's output (NaN in its weights or normalization statistics?)"
            )
        return array

    def step(self, action: np.ndarray):
        self._refuse_if_closed("step")
        action = self._checked_action(action)
        self._ensure_env()
        raw_obs, reward, goal_met, _ = self._env.step(action)  # LIBERO's "done" is its goal check
        inner = self._env.env
        self.monitor.update(inner, constraints=self.constraint_monitors)
        gripper = raw_obs["robot0_gripper_qpos"]
        self.outcome.update(raw_obs["robot0_eef_pos"], float(gripper[0] - gripper[1]),
                            body_position(inner, self.elegant_task.manipulated))
        task_success = self._judge(inner, bool(goal_met and self.monitor.settled))
        elegant = task_success and all(self.monitor.criteria().values())
        info = self._info(task_success, elegant)
        self._steps += 1
        truncated = not task_success and self._steps >= self._max_episode_steps
        if task_success or truncated:
            self._write_episode(info)
        return self._format_raw_obs(raw_obs), float(reward), task_success, truncated, info

    def _judge(self, inner: Any, goal_met_and_settled: bool) -> bool:
        """Task success: the goal met in a settled scene, with the same ITC verdict, for `HOLD_STEPS` steps.

        The verdict of the hold's last step is recorded (once) as the episode's goal violations.
        """
        if self._judged:
            return True
        if not goal_met_and_settled:
            self._hold = None
            return False
        failures = self.monitor.goal_failures(inner, self._itc_states) if self.constraint_monitors else []
        verdict = [(v.check, v.key) for v in failures]
        if self._hold is None or [(v.check, v.key) for v in self._hold[1]] != verdict:
            self._hold = (0, failures)  # (re)start the hold: the verdict changed, or the scene just settled
        held, _ = self._hold
        self._hold = (held + 1, failures)
        if held + 1 < HOLD_STEPS:
            return False
        self._judged = True
        self.monitor.record(failures)
        return True

    def _write_episode(self, info: dict) -> None:
        if self.stats_dir is None:
            return
        record = {key: value for key, value in info.items() if key != "task_id"}
        record.update({"suite_task_index": self.task_id, "steps": self._steps, "init_state": self._episode_init_state})
        grasped = is_grasping(self._env.env, self.elegant_task.manipulated)
        record["outcome"] = self.outcome.summary(bool(info["task_success"]), grasped_at_end=grasped)
        path = Path(self.stats_dir)
        path.mkdir(parents=True, exist_ok=True)
        with open(path / EPISODES_FILE, "a") as f:  # one short write per line: safe across worker processes
            f.write(json.dumps(record) + "\n")

    def _info(self, task_success: bool, elegant: bool) -> dict:
        criteria = self.monitor.criteria()
        info = {
            "task": self.elegant_task.name,
            "task_id": self.task_id,
            "task_success": task_success,
            "elegant_success": elegant,
            "is_success": elegant if self.success_metric == "elegant" else task_success,
            "violations": [v.to_dict() for v in self.monitor.violations],
        }
        info.update({f"itc_{criterion}": criteria[criterion] for criterion in CRITERIA})
        return info


def robot_state_vector(eef_pos: np.ndarray, eef_quat: np.ndarray, gripper_qpos: np.ndarray) -> np.ndarray:
    """LeRobot's 8-D LIBERO state: end-effector position, its orientation as axis-angle, gripper joints
    (what LeRobot's LIBERO processor computes from the camera observation type)."""
    from robosuite.utils.transform_utils import quat2axisangle

    return np.concatenate([eef_pos, quat2axisangle(eef_quat), gripper_qpos])


def _body_quat(env: Any, name: str) -> np.ndarray:
    return np.array(env.sim.data.body_xquat[env.obj_body_id[name]])


def make_libero_elegant_env(task_name: str, **kwargs: Any) -> LiberoElegantEnv:
    """Module-level factory (picklable for LeRobot's forkserver vector-env workers)."""
    return LiberoElegantEnv(task_name, **kwargs)
