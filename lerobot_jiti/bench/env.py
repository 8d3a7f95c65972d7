"""`lerobot-jiti-bench env`: LIBERO-Elegant step time with and without the ITC monitors, state-only speed.

The same scripted elegant pick-and-place episode (T-0, init state 0) is replayed with the constraint monitors
on and off, in the state-only type (no rendering) and with two 256 px cameras; per-step times are medians.
"""

from __future__ import annotations

import statistics
import time

from lerobot_jiti.machine import machine_label


def _episode_step_ms(env, steps: int) -> float:
    from lerobot_jiti.envs.libero_elegant.scripted import PickPlaceScript

    env.init_state_id = 0
    env.reset(seed=0)
    script = PickPlaceScript(env, "elegant")
    samples = []
    for _ in range(steps):
        action = script.act()
        start = time.perf_counter()
        _, _, terminated, _, _ = env.step(action)
        samples.append((time.perf_counter() - start) * 1000.0)
        if terminated:
            break
    return statistics.median(samples)


def bench_env(state_steps: int, pixel_steps: int) -> dict:
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    results: dict = {
        "benchmark": "env",
        "task": "T-0",
        "machine": machine_label(),
        "renderer": "MuJoCo EGL (offscreen)",
    }
    for obs_type, steps, size in (("state", state_steps, 64), ("pixels_agent_pos", pixel_steps, 256)):
        times = {}
        for monitors in (True, False):
            env = LiberoElegantEnv(
                "T-0", obs_type=obs_type, constraint_monitors=monitors, observation_height=size, observation_width=size
            )
            try:
                _episode_step_ms(env, 3)  # warm-up (first reset builds the simulation)
                times[monitors] = _episode_step_ms(env, steps)
            finally:
                env.close()
        name = "state" if obs_type == "state" else "pixels_256"
        results[f"{name}_step_ms_with_monitors"] = round(times[True], 3)
        results[f"{name}_step_ms_without_monitors"] = round(times[False], 3)
        results[f"{name}_monitor_overhead_fraction"] = round(times[True] / times[False] - 1.0, 4)
    results["state_steps_per_s"] = round(1000.0 / results["state_step_ms_with_monitors"], 1)
    return results
