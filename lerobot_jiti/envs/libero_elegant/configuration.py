"""`--env.type=libero_elegant`: LIBERO-Elegant tasks with implicit-task-constraint checks (see `env.py`).

Builds on LeRobot's LIBERO env config (cameras, image size, control mode, init states, hard resets are the
same options), so `lerobot-eval --env.type=libero_elegant --policy.path=<any LIBERO policy>` works as with
`--env.type=libero`, and its `pc_success` is the Elegant Success Rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import gymnasium as gym
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig, LiberoEnv, _make_vec_env_cls
from lerobot.processor import PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_jiti.envs.libero_elegant.tasks import ENV_STATE_DIM, STATE_DIM, SUITES, suite_tasks

OBS_TYPES = ("pixels_agent_pos", "state")
SUCCESS_METRICS = ("elegant", "task")


@EnvConfig.register_subclass("libero_elegant")
@dataclass
class LiberoElegantEnvConfig(LiberoEnv):
    """LIBERO-Elegant: the paper's 8 tasks (T-0..T-7) and the seen/unseen generalization suites.

    `--env.task` picks the suite: `libero_elegant` (T-0..T-7), `libero_elegant_seen` (milk, ketchup,
    alphabet soup) or `libero_elegant_unseen` (salad dressing, BBQ sauce, tomato sauce, orange juice);
    `--env.task_ids` selects tasks within it by position (e.g. `[0,2]` = T-0 and T-2).
    """

    # Suite to evaluate (see the class docstring).
    task: str = "libero_elegant"
    # "pixels_agent_pos" (two cameras + robot state, LeRobot's LIBERO layout) or "state" (no rendering:
    # 8-D robot state + object poses as observation.environment_state, for fast CPU experiments).
    obs_type: str = "pixels_agent_pos"
    # What `is_success` (and so lerobot-eval's pc_success) reports: "elegant" (success AND every constraint)
    # or "task" (plain LIBERO success, judged after release and settling).
    success_metric: str = "elegant"
    # Run the constraint monitors. Only for measuring their cost: without them elegance is not judged.
    constraint_monitors: bool = True
    # Folder where the env appends one JSON line per finished episode (`libero_elegant_episodes.jsonl`:
    # task, success flags, violations), read by `lerobot-jiti-report`; typically lerobot-eval's --output_dir.
    stats_dir: str | None = None
    # Camera images side (LeRobot's LIBERO default is 360; LIBERO checkpoints of SmolVLA use 256).
    observation_height: int = 256
    observation_width: int = 256

    def __post_init__(self) -> None:
        if self.task not in SUITES:
            raise ValueError(f"unknown LIBERO-Elegant suite --env.task={self.task!r}; valid: {', '.join(SUITES)}")
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"--env.obs_type={self.obs_type!r} is not one of {list(OBS_TYPES)}")
        if self.success_metric not in SUCCESS_METRICS:
            raise ValueError(f"--env.success_metric={self.success_metric!r} is not one of {list(SUCCESS_METRICS)}")
        if self.obs_type == "state":
            if not self.hard_reset and not self.init_states:
                raise ValueError("hard_reset=False requires init_states=True")
            self.features = {
                ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(7,)),
                "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
                "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIM,)),
            }
            self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
            return
        super().__post_init__()

    @property
    def gym_kwargs(self) -> dict:
        kwargs = {
            "obs_type": self.obs_type,
            "observation_height": self.observation_height,
            "observation_width": self.observation_width,
            "control_freq": self.fps,
            "hard_reset": self.hard_reset,
            "success_metric": self.success_metric,
            "constraint_monitors": self.constraint_monitors,
            "stats_dir": self.stats_dir,
        }
        return kwargs

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        from lerobot.envs.utils import freeze_after_episode_end

        from lerobot_jiti.lerobot_compat import lazy_async_vector_env

        from lerobot_jiti.envs.libero_elegant.env import make_libero_elegant_env

        tasks = suite_tasks(self.task, self.task_ids)
        env_cls = _make_vec_env_cls(use_async_envs, n_envs)
        out: dict[int, gym.vector.VectorEnv] = {}
        for task_id, task in tasks:
            fns = [
                partial(
                    make_libero_elegant_env,
                    task.name,
                    episode_index=episode_index,
                    n_envs=n_envs,
                    camera_name=self.camera_name,
                    init_states=self.init_states,
                    episode_length=self.episode_length,
                    control_mode=self.control_mode,
                    camera_name_mapping=self.camera_name_mapping,
                    **self.gym_kwargs,
                )
                for episode_index in range(n_envs)
            ]
            if env_cls is gym.vector.AsyncVectorEnv:
                out[task_id] = lazy_async_vector_env(fns)
            else:
                # frozen after its episode, like LeRobot's async envs: exactly one episode per sub-env and rollout
                out[task_id] = gym.vector.SyncVectorEnv(
                    [freeze_after_episode_end(fn) for fn in fns], autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP
                )
        return {self.task: out}

    def get_env_processors(self):
        if self.obs_type == "state":
            return PolicyProcessorPipeline(steps=[]), PolicyProcessorPipeline(steps=[])
        return super().get_env_processors()
