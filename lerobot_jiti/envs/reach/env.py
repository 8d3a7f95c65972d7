"""A point end-effector reaching a target in a 1 m cube, rendered by numpy (no simulator, no GPU).

It exists so that every LeRobot entry point (lerobot-eval, lerobot-rollout tests) can run a real policy in
seconds on a CPU. Its layout matches LeRobot's LIBERO one, so LIBERO-shaped policies plug in unchanged:
`agent_pos` 8-D (end-effector xyz, 3 rotation placeholders, 2 gripper fingers), action 7-D
(delta xyz, 3 ignored rotation deltas, gripper), cameras "image" (top view, x/y) and "image2" (side
view, x/z), task "reach the red target".
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

TASK = "reach the red target"
STEP_SIZE = 0.05  # metres per unit of delta action
SUCCESS_RADIUS = 0.08  # metres


class JitiReachEnv(gym.Env):
    """Reach a random target with a point end effector; success when within SUCCESS_RADIUS."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, image_size: int = 64, max_episode_steps: int = 50):
        super().__init__()
        self.image_size = image_size
        self._max_episode_steps = max_episode_steps
        self.task = TASK
        self.task_description = TASK
        self.render_mode = "rgb_array"
        pixels = gym.spaces.Box(0, 255, (image_size, image_size, 3), dtype=np.uint8)
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({"image": pixels, "image2": pixels}),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (8,), dtype=np.float64),
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), dtype=np.float32)
        self._position = np.zeros(3)
        self._target = np.zeros(3)
        self._gripper = 0.0
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._position = self.np_random.uniform(0.2, 0.8, size=3)
        self._target = self.np_random.uniform(0.2, 0.8, size=3)
        self._gripper = 0.0
        self._steps = 0
        return self._observation(), {"is_success": False}

    def step(self, action: np.ndarray):
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._position = np.clip(self._position + STEP_SIZE * action[:3], 0.0, 1.0)
        self._gripper = float(action[6])
        self._steps += 1
        distance = float(np.linalg.norm(self._position - self._target))
        success = distance < SUCCESS_RADIUS
        truncated = self._steps >= self._max_episode_steps
        return self._observation(), -distance, success, truncated and not success, {"is_success": success}

    def render(self) -> np.ndarray:
        return self._draw(0, 1)

    def _observation(self) -> dict[str, Any]:
        state = np.concatenate([self._position, np.zeros(3), [self._gripper, -self._gripper]])
        return {"pixels": {"image": self._draw(0, 1), "image2": self._draw(0, 2)}, "agent_pos": state}

    def _draw(self, axis_u: int, axis_v: int) -> np.ndarray:
        size = self.image_size
        image = np.full((size, size, 3), 40, dtype=np.uint8)
        for point, color in ((self._target, (220, 30, 30)), (self._position, (30, 200, 60))):
            u = int(np.clip(point[axis_u] * (size - 1), 0, size - 1))
            v = int(np.clip((1.0 - point[axis_v]) * (size - 1), 0, size - 1))
            image[max(v - 2, 0) : v + 3, max(u - 2, 0) : u + 3] = color
        return image
