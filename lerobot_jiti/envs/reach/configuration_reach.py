"""`--env.type=jiti_reach`: the plugin's small test/quickstart environment (see `env.py`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import freeze_after_episode_end
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE


@EnvConfig.register_subclass("jiti_reach")
@dataclass
class JitiReachEnvConfig(EnvConfig):
    """A point end effector reaching a red target; LIBERO-shaped observations and actions."""

    # Task name (only one task exists).
    task: str | None = "reach"
    # Control frequency reported to LeRobot (videos, recordings).
    fps: int = 10
    # Episode length limit in steps.
    episode_length: int = 50
    # Side of the square camera images in pixels.
    image_size: int = 64
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "pixels/image": f"{OBS_IMAGES}.image",
            "pixels/image2": f"{OBS_IMAGES}.image2",
        }
    )

    def __post_init__(self) -> None:
        if self.episode_length < 1:
            raise ValueError(f"--env.episode_length must be >= 1, got {self.episode_length}")
        if self.image_size < 8:
            raise ValueError(f"--env.image_size must be >= 8 pixels, got {self.image_size}")
        shape = (self.image_size, self.image_size, 3)
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(7,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(8,)),
            "pixels/image": PolicyFeature(type=FeatureType.VISUAL, shape=shape),
            "pixels/image2": PolicyFeature(type=FeatureType.VISUAL, shape=shape),
        }

    @property
    def gym_kwargs(self) -> dict:
        return {"image_size": self.image_size, "max_episode_steps": self.episode_length}

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        from lerobot_jiti.envs.reach.env import JitiReachEnv

        def make_one() -> gym.Env:
            return JitiReachEnv(**self.gym_kwargs)

        env_cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        extra = {"context": "forkserver"} if env_cls is gym.vector.AsyncVectorEnv else {}
        vec = env_cls(
            [freeze_after_episode_end(make_one) for _ in range(n_envs)],
            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
            **extra,
        )
        return {self.type: {0: vec}}
