"""`lerobot-jiti-bench env`: LIBERO-Elegant step time with and without the ITC monitors, state-only speed.

The same scripted elegant pick-and-place episode (T-0, init state 0) is replayed with the constraint monitors
on and off, in the state-only type (no rendering) and with two 256 px cameras. Two figures per type:

- `*_monitor_overhead_fraction`: median step time with monitors over without, minus 1. Episodes alternate
  on / off `repeats` times so slow phases of a shared machine hit both alike; still noisy (+-10 % run to run on
  2 shared cores), so it is reported beside
- `*_monitor_time_fraction`: the time spent inside the monitor itself (its per-step update and the sub-step fall
  probe), measured directly during the monitored episodes, over their whole step time: the monitors' share of a
  step, free of the run-to-run noise of the difference.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from lerobot_jiti.machine import machine_label


class _MonitorTimer:
    """Accumulates the time spent in one env's monitor update and fall-probe samples (wrapped per instance)."""

    def __init__(self, env: Any):
        self.seconds = 0.0
        monitor, probe = env.monitor, env.monitor.fall_probe
        self._wrap(monitor, "update")
        self._wrap(probe, "sample")

    def _wrap(self, owner: Any, name: str) -> None:
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        setattr(owner, name, timed)


def _episode_step_times(env, steps: int) -> list[float]:
    """Seconds per `env.step` of one scripted elegant episode (at most `steps`)."""
    from lerobot_jiti.envs.libero_elegant.scripted import ScriptedDemonstrator

    env.init_state_id = 0
    env.reset(seed=0)
    script = ScriptedDemonstrator(env, "elegant")
    samples = []
    for _ in range(steps):
        action = script.act()
        start = time.perf_counter()
        _, _, terminated, _, _ = env.step(action)
        samples.append(time.perf_counter() - start)
        if terminated:
            break
    return samples


def bench_env(state_steps: int, pixel_steps: int, repeats: int = 3) -> dict:
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    results: dict = {
        "benchmark": "env",
        "task": "T-0",
        "machine": machine_label(),
        "renderer": "MuJoCo EGL (offscreen)",
        "repeats": repeats,
    }
    for obs_type, steps, size in (("state", state_steps, 64), ("pixels_agent_pos", pixel_steps, 256)):
        envs = {
            monitors: LiberoElegantEnv("T-0", obs_type=obs_type, constraint_monitors=monitors,
                                       observation_height=size, observation_width=size)
            for monitors in (True, False)
        }
        try:
            for env in envs.values():
                _episode_step_times(env, 3)  # warm-up (first reset builds the simulation)
            timer = _MonitorTimer(envs[True])
            times: dict[bool, list[float]] = {True: [], False: []}
            for _ in range(repeats):
                for monitors, env in envs.items():
                    times[monitors] += _episode_step_times(env, steps)
        finally:
            for env in envs.values():
                env.close()
        name = "state" if obs_type == "state" else "pixels_256"
        with_ms, without_ms = (statistics.median(times[m]) * 1000.0 for m in (True, False))
        results[f"{name}_step_ms_with_monitors"] = round(with_ms, 3)
        results[f"{name}_step_ms_without_monitors"] = round(without_ms, 3)
        results[f"{name}_monitor_overhead_fraction"] = round(with_ms / without_ms - 1.0, 4)
        results[f"{name}_monitor_time_fraction"] = round(timer.seconds / sum(times[True]), 4)
    results["state_steps_per_s"] = round(1000.0 / results["state_step_ms_with_monitors"], 1)
    return results
