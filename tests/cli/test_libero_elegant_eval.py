"""`lerobot-eval --env.type=libero_elegant` (unchanged) with tiny policies; `lerobot-jiti-report` on its output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lerobot.scripts.lerobot_eval import main as lerobot_eval_main

from lerobot_jiti.report.cli import main as report_main
from tests.cli_calls import call_lerobot_script, call_main

BIN = Path(sys.executable).parent


def run(command: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    return result


@pytest.fixture(scope="module")
def tiny_state_act(tmp_path_factory) -> Path:
    from lerobot_jiti.envs.libero_elegant.tasks import ENV_STATE_DIM
    from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy

    return build_tiny_state_policy("act", tmp_path_factory.mktemp("act"), env_dim=ENV_STATE_DIM)


def test_state_only_eval_with_async_workers_and_report(tiny_state_act, tmp_path):
    run([
        str(BIN / "lerobot-eval"),
        f"--policy.path={tiny_state_act}",
        "--policy.device=cpu",
        "--env.type=libero_elegant",
        "--env.obs_type=state",
        "--env.task_ids=[2]",  # one task: each async worker re-imports LeRobot and robosuite (~40 s here)
        "--env.episode_length=25",
        f"--env.stats_dir={tmp_path}",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=true",
        f"--output_dir={tmp_path}",
    ])
    episodes = [json.loads(line) for line in (tmp_path / "libero_elegant_episodes.jsonl").read_text().splitlines()]
    assert sorted(e["task"] for e in episodes) == ["T-2", "T-2"]
    assert all(e["steps"] == 25 and not e["task_success"] for e in episodes)  # random weights, truncated
    result = call_main(report_main, str(tmp_path))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["overall"]["episodes"] == 2
    assert report["overall"]["esr"] == report["lerobot_eval_pc_success"]
    assert "| T-2 |" in result.stdout and (tmp_path / "report.md").is_file()
    failures = report["overall"]["task_failures"]  # every truncated episode classified, none unrecorded
    modes = ("missed_grasp", "not_taken", "held_at_time_limit", "left_off_goal")
    assert failures["count"] == 2 and failures["unrecorded"] == 0 and sum(failures[m] for m in modes) == 2
    assert [e["outcome"]["failure_mode"] in modes for e in episodes] == [True] * 2
    assert "| overall | 2 |" in result.stdout


def camera_eval(base, tmp_path, *policy_args: str):
    """`lerobot-eval` of jiti over `base` on one 12-step T-0 episode with both 64 px cameras, in this process
    (synchronous: one env)."""
    return call_lerobot_script(
        lerobot_eval_main,
        "--policy.type=jiti",
        f"--policy.base_policy_path={base}",
        *policy_args,
        "--policy.device=cpu",
        f"--policy.stats_dir={tmp_path}",
        "--env.type=libero_elegant",
        "--env.task_ids=[0]",
        "--env.episode_length=12",
        "--env.observation_height=64",
        "--env.observation_width=64",
        f"--env.stats_dir={tmp_path}",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        "--eval.use_async_envs=false",
        f"--output_dir={tmp_path}",
    )


def test_camera_eval_runs_a_libero_shaped_smolvla(tiny_smolvla, tmp_path):
    """In this process (the async test above runs the installed script)."""
    evaluated = camera_eval(tiny_smolvla, tmp_path, "--policy.mode=full", "--policy.num_candidates=2")
    assert evaluated.returncode == 0, evaluated.stderr[-4000:]
    info = json.loads((tmp_path / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    result = call_main(report_main, str(tmp_path), "--plot_episodes", "0")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["overall"]["interventions_per_episode"] == 2  # full mode, 12 steps, chunks of 10
    assert (tmp_path / "q_trace_0.png").stat().st_size > 1000 and "q_trace_0.png" in result.stdout


def test_report_figures_on_known_episodes(tmp_path):
    from lerobot_jiti.report.cli import build_report

    rows = [
        {"task": "T-0", "task_success": True, "elegant_success": True},
        {"task": "T-0", "task_success": True, "elegant_success": False, "itc_target_pose": False},
        {"task": "T-0", "task_success": False, "elegant_success": False, "itc_task_sequence": False},
        {"task": "T-2", "task_success": True, "elegant_success": True},
    ]
    for row in rows:
        for criterion in ("task_sequence", "target_pose", "pose_alignment", "collision_free"):
            row.setdefault(f"itc_{criterion}", True)
    (tmp_path / "libero_elegant_episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    report = build_report(tmp_path)
    assert report["tasks"]["T-0"]["sr"] == pytest.approx(200 / 3) and report["tasks"]["T-0"]["esr"] == pytest.approx(100 / 3)
    assert report["overall"]["esr"] == 50.0 and report["overall"]["violation_rate_target_pose"] == 25.0


def test_report_without_episodes_says_how_to_get_them(tmp_path):
    result = subprocess.run([str(BIN / "lerobot-jiti-report"), str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "--output_dir of a finished lerobot-eval run" in result.stderr and "--env.stats_dir" in result.stderr


def test_a_diffusion_bases_episodes_do_not_depend_on_the_tasks_run_before(tmp_path):
    """jiti's noise streams count episodes per task, and a diffusion base's observation history (which keeps
    only tensors) must not hide the task from them: T-1's episode decides alike after T-0's in one lerobot-eval
    as alone, so splitting an evaluation by task (or not) changes no episode."""
    from lerobot_jiti.envs.libero_elegant.tasks import ENV_STATE_DIM
    from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy

    # DDIM: its chunk is a function of the initial noise alone (DDPM also draws from torch's global generator)
    base = build_tiny_state_policy("diffusion", tmp_path / "diffusion", env_dim=ENV_STATE_DIM,
                                   noise_scheduler_type="DDIM")

    def evaluate(task_ids: str) -> list[dict]:
        out = tmp_path / f"tasks{task_ids}"
        result = call_lerobot_script(
            lerobot_eval_main, "--policy.type=jiti", f"--policy.base_policy_path={base}", "--policy.mode=full",
            "--policy.num_candidates=3", "--policy.critic_chunk_length=8", "--policy.device=cpu",
            f"--policy.stats_dir={out}", "--env.type=libero_elegant", f"--env.task_ids={task_ids}",
            "--env.obs_type=state", "--env.episode_length=17", f"--env.stats_dir={out}", "--eval.n_episodes=1",
            "--eval.batch_size=1", "--eval.use_async_envs=false", "--seed=3", f"--output_dir={out}",
        )
        assert result.returncode == 0, result.stderr[-4000:]
        return [json.loads(line) for line in (out / "jiti_episodes.jsonl").read_text().splitlines()]

    both, alone = evaluate("[0,1]"), evaluate("[1]")
    assert len(both) == 2 and len(alone) == 1
    assert both[1]["steps"] == alone[0]["steps"] == [0, 8, 16]  # three decisions of chunks of 8
    assert both[1]["q"] == alone[0]["q"] and both[1]["chosen_index"] == alone[0]["chosen_index"]
    assert both[0]["q"] != alone[0]["q"]  # another task's episode: other observations, other candidates
