"""`lerobot-eval` (unchanged) drives the jiti policy on the plugin's `jiti_reach` env, in every mode."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lerobot.scripts.lerobot_eval import main as lerobot_eval_main

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from lerobot_jiti.sampling.noise_streams import EpisodeNoiseStreams
from tests.cli_calls import call_lerobot_script

LEROBOT_EVAL = str(Path(sys.executable).with_name("lerobot-eval"))
CPU = torch.device("cpu")


def lerobot_eval(output_dir: Path, *policy_args: str, seed: int = 1000, in_process: bool = True
                 ) -> tuple[dict, list[dict]]:
    """`lerobot-eval` on 2 synchronous jiti_reach episodes; in this process unless `in_process=False` (the
    installed script, which must find the plugin by itself)."""
    args = [
        *policy_args,
        "--policy.device=cpu",
        "--policy.critic_errors=raise",  # a critic fault fails the test instead of running the base
        f"--policy.stats_dir={output_dir}",
        "--env.type=jiti_reach",
        "--env.episode_length=20",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=false",  # worker processes would re-import torch and LeRobot (~11 s)
        f"--seed={seed}",
        f"--output_dir={output_dir}",
    ]
    if in_process:
        result = call_lerobot_script(lerobot_eval_main, *args)
    else:
        env = {**os.environ, "HF_HUB_OFFLINE": "1"}
        result = subprocess.run([LEROBOT_EVAL, *args], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    info = json.loads((output_dir / "eval_info.json").read_text())
    episodes = [json.loads(line) for line in (output_dir / "jiti_episodes.jsonl").read_text().splitlines()]
    return info, episodes


@pytest.mark.parametrize(
    ("mode_args", "check"),
    [
        (["--policy.mode=off"], "off"),  # N stays at its default (8): unused with mode off, not refused
        (["--policy.mode=full", "--policy.num_candidates=4"], "full"),
        (["--policy.mode=jiti", "--policy.threshold=0.0", "--policy.num_candidates=4"], "jiti"),
    ],
)
def test_eval_runs_every_mode(tiny_smolvla, tmp_path, mode_args, check):
    info, episodes = lerobot_eval(
        tmp_path, "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}", *mode_args,
        in_process=check != "jiti",
    )
    assert info["overall"]["n_episodes"] == 2
    assert len(episodes) == 2
    for episode in episodes:
        assert episode["decisions"] == 2  # 20 steps, n_action_steps = 10
        assert episode["steps"] == [0, 10]
        if check == "off":
            assert episode["interventions"] == 0 and episode["chosen_index"] == [0, 0]
        elif check == "full":
            assert episode["interventions"] == 2
            assert all(0 <= i < 4 for i in episode["chosen_index"])
        else:
            assert episode["intervened"] == [dq > 0.0 for dq in episode["dq"]]
            assert episode["intervened"][0] is False


def test_eval_selects_by_softmax_from_each_episodes_stream_and_by_medoid(tiny_smolvla, tmp_path):
    """The V-GPS and OpenTau rules through lerobot-eval. At a huge beta a softmax draw is the largest of the
    candidate stream's uniforms, drawn after the candidates' noise: recomputed here from (seed, episode) alone.
    The medoid ignores Q: with two candidates both are equally central and the base's own chunk (0) is kept."""
    policy = JitiPolicy(JitiConfig(base_policy_path=str(tiny_smolvla), device="cpu", push_to_hub=False))
    streams = EpisodeNoiseStreams(1000, policy.sampler.noise_shape)  # lerobot-eval --seed=1000
    streams.start_episodes(["reach the red target"] * 2)  # jiti_reach's task, episodes 0 and 1
    expected = []
    for _ in range(2):  # two decisions per 20-step episode
        streams.default_noise(CPU), streams.candidate_noise(3, CPU)
        expected.append(streams.selection_uniforms(4, CPU).argmax(dim=1).tolist())
    _, episodes = lerobot_eval(tmp_path / "softmax", "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}",
                               "--policy.mode=full", "--policy.num_candidates=4", "--policy.selection=softmax",
                               "--policy.selection_temperature=1e9")
    assert [e["chosen_index"] for e in episodes] == [list(row) for row in zip(*expected, strict=True)]
    assert len({i for e in episodes for i in e["chosen_index"]}) > 1  # not a constant that happens to match
    _, episodes = lerobot_eval(tmp_path / "medoid", "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}",
                               "--policy.mode=full", "--policy.num_candidates=2", "--policy.selection=medoid")
    assert [(e["interventions"], e["chosen_index"]) for e in episodes] == [(2, [0, 0])] * 2
    _, kept = lerobot_eval(tmp_path / "medoid_kept", "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}",
                           "--policy.mode=full", "--policy.num_candidates=2", "--policy.selection=medoid",
                           "--policy.medoid_discrete_dims=[-1]")  # parsed as a list; candidate 0 always qualifies
    assert [(e["interventions"], e["chosen_index"]) for e in kept] == [(2, [0, 0])] * 2


def test_eval_runs_jiti_on_top_of_the_medoid(tiny_smolvla, tmp_path):
    """--policy.default_chunk=medoid: where JITI does not intervene (here nowhere: tau = 1e9) each decision executes
    the medoid of the N candidates, which is not always the base's own chunk, and its Q is what the trigger logs."""
    _, episodes = lerobot_eval(tmp_path, "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}",
                               "--policy.mode=jiti", "--policy.default_chunk=medoid", "--policy.num_candidates=4",
                               "--policy.threshold=1e9")
    assert all(e["interventions"] == 0 and len(e["chosen_index"]) == 2 for e in episodes)
    assert any(index != 0 for e in episodes for index in e["chosen_index"])
    assert all(e["chosen_q"] == e["q"] and all(math.isfinite(q) for q in e["q"]) for e in episodes)


def test_eval_intervenes_where_the_candidates_split_on_a_discrete_dim(tiny_smolvla, tmp_path):
    """--policy.trigger_on_discrete_split through lerobot-eval: with tau = 1e9 the trigger alone never fires, yet
    every decision intervenes, because the tiny base's 4 candidates lie on both sides of 0 on dim 0 at every
    decision (its chunks are near 0 everywhere); without the flag the same run never intervenes."""
    settings = ["--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}", "--policy.mode=jiti",
                "--policy.default_chunk=medoid", "--policy.medoid_discrete_dims=[0]", "--policy.num_candidates=4",
                "--policy.threshold=1e9"]
    _, split = lerobot_eval(tmp_path / "split", *settings, "--policy.trigger_on_discrete_split=true")
    assert [(e["decisions"], e["interventions"]) for e in split] == [(2, 2)] * 2
    assert all(dq <= 1e9 for e in split for dq in e["dq"])  # not the fluctuation: the split
    _, plain = lerobot_eval(tmp_path / "plain", *settings)
    assert [(e["decisions"], e["interventions"]) for e in plain] == [(2, 0)] * 2


def test_saved_checkpoint_reloads_through_policy_path(tiny_smolvla, tmp_path):
    policy = JitiPolicy(
        JitiConfig(
            base_policy_path=str(tiny_smolvla), mode="full", num_candidates=4, device="cpu", push_to_hub=False
        )
    )
    checkpoint = tmp_path / "jiti_checkpoint"
    policy.save_pretrained(checkpoint)
    first_info, first = lerobot_eval(tmp_path / "run1", f"--policy.path={checkpoint}")
    second_info, second = lerobot_eval(tmp_path / "run2", f"--policy.path={checkpoint}")
    rewards = [t["metrics"]["sum_rewards"] for t in first_info["per_task"]]
    assert rewards == [t["metrics"]["sum_rewards"] for t in second_info["per_task"]]
    assert [e["chosen_index"] for e in first] == [e["chosen_index"] for e in second]
    assert [e["q"] for e in first] == [e["q"] for e in second]
    assert all(e["interventions"] == 2 for e in first)  # the saved mode (full) came back


def test_rollout_loader_builds_the_checkpoint(tiny_smolvla, tmp_path):
    """lerobot-rollout loads `--policy.path` through `_load_pretrained_policy`; it must give a JitiPolicy."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.rollout.context import _load_pretrained_policy

    JitiPolicy(
        JitiConfig(base_policy_path=str(tiny_smolvla), device="cpu", push_to_hub=False)
    ).save_pretrained(tmp_path / "ckpt")
    config = PreTrainedConfig.from_pretrained(tmp_path / "ckpt")
    config.pretrained_path = tmp_path / "ckpt"
    policy = _load_pretrained_policy(config)
    assert isinstance(policy, JitiPolicy) and policy.config.mode == "jiti"


def test_eval_of_any_env_leaves_a_jiti_summary_that_the_report_reads(tiny_smolvla, tmp_path):
    """No --policy.stats_dir and no --output_dir (LeRobot's dated folder): the episodes and jiti_summary.json go
    beside eval_info.json, the summary is the last thing logged, and lerobot-jiti-report reads the run."""
    result = subprocess.run(
        [LEROBOT_EVAL, "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}", "--policy.mode=full",
         "--policy.num_candidates=4", "--policy.device=cpu", "--env.type=jiti_reach", "--env.episode_length=20",
         "--eval.n_episodes=2", "--eval.batch_size=2", "--eval.use_async_envs=false"],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, cwd=tmp_path, timeout=600,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    (eval_info,) = (tmp_path / "outputs" / "eval").glob("*/*/eval_info.json")
    output_dir = eval_info.parent
    summary = json.loads((output_dir / "jiti_summary.json").read_text())
    assert (summary["episodes"], summary["decisions"], summary["interventions"]) == (2, 4, 4)  # full: every decision
    assert summary["intervention_rate"] == 1.0 and summary["decision_ms_median"] > 0
    assert len((output_dir / "jiti_episodes.jsonl").read_text().splitlines()) == 2
    log = result.stdout + result.stderr
    assert "jiti: 2 episodes, 2.00 interventions per episode (100.0 % of 4 decisions), decision" in log

    report = subprocess.run([str(Path(sys.executable).with_name("lerobot-jiti-report")), str(output_dir)],
                            capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr[-2000:]
    assert "| overall | 2 |" in report.stdout
    assert "JITI: 2.00 interventions per episode (2.0 decisions, intervention rate 100.0 %)" in report.stdout
    assert json.loads((output_dir / "report.json").read_text())["jiti"]["interventions"] == 4


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (["--policy.mode=off", "--policy.num_candidates=8"],
         "--policy.mode=off never samples candidates, so --policy.num_candidates=8 would be silently ignored: "
         "remove it, or use mode full/jiti"),
        (["--policy.base_policy_path=outputs/no/such/base"],
         "--policy.base_policy_path=outputs/no/such/base: no such folder; pass an existing checkpoint folder or a "
         "Hub repo id (owner/name)"),
        (["--policy.base_policy_path=lerobot/smolvla_base"],
         "--policy.base_policy_path=lerobot/smolvla_base is not a local folder, and the Hugging Face Hub is offline "
         "(HF_HUB_OFFLINE=1) with no cached copy of it: pass a local checkpoint folder, or unset HF_HUB_OFFLINE to "
         "download it"),
        (["--policy.medoid_discrete_dims=[6]"],
         "--policy.medoid_discrete_dims=[6] only shapes the medoid, which this run never takes (--policy.mode=jiti, "
         "--policy.selection=best, --policy.default_chunk=base), so it would be silently ignored: add "
         "--policy.selection=medoid (mode full or jiti) or --policy.default_chunk=medoid (mode jiti), or remove it"),
    ],
    ids=["candidates-with-mode-off", "missing-base-folder", "hub-base-offline", "discrete-dims-without-medoid"],
)
def test_a_refused_setting_ends_lerobot_eval_in_one_line_before_any_env(
        tiny_smolvla, tmp_path, monkeypatch, settings, message):
    """lerobot-eval's own `main` in this process (the next test runs the installed script and its exit hook)."""
    base = [] if any(s.startswith("--policy.base_policy_path") for s in settings) else [
        f"--policy.base_policy_path={tiny_smolvla}"]
    monkeypatch.chdir(tmp_path)  # the relative base path is the user's working directory's
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    result = call_lerobot_script(
        lerobot_eval_main, "--policy.type=jiti", *base, *settings, "--policy.device=cpu", "--env.type=jiti_reach",
        "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'eval'}",
    )
    assert result.returncode != 0
    # draccus reports a refused `--policy.type=...` choice under LeRobot's "error: `policy`: ..." line
    assert result.stderr.strip().splitlines()[-1] == f"    PreTrainedConfig: {message}"
    assert "Traceback" not in result.stderr
    assert "Making environment" not in result.stdout + result.stderr and not (tmp_path / "eval").exists()


def test_a_refused_setting_on_a_saved_checkpoint_is_one_error_line(tiny_smolvla, tmp_path):
    """`--policy.path=<jiti checkpoint>` with a setting the run would ignore: `error: <what to change>` alone."""
    checkpoint = tmp_path / "ckpt"
    JitiPolicy(JitiConfig(base_policy_path=str(tiny_smolvla), device="cpu", push_to_hub=False)).save_pretrained(
        checkpoint)
    result = subprocess.run(
        [LEROBOT_EVAL, f"--policy.path={checkpoint}", "--policy.mode=off", "--policy.selection=worst",
         "--env.type=jiti_reach", "--eval.n_episodes=1", f"--output_dir={tmp_path / 'eval'}"],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=600,
    )
    assert result.returncode == 1
    assert result.stderr.strip().splitlines()[-1] == (
        "error: --policy.selection=worst has no effect with --policy.mode=off; remove it")
    assert "Traceback" not in result.stderr and not (tmp_path / "eval").exists()


def test_lerobot_eval_refuses_an_override_of_the_saved_critics_definition_in_one_line(tiny_smolvla, tmp_path):
    """`--policy.path=<jiti checkpoint> --policy.critic_ensemble_size=3`: the critic was trained with 2 heads, so its
    weights cannot be read as 3. The installed script ends with the flag to remove, before any env is made."""
    checkpoint = tmp_path / "ckpt"
    JitiPolicy(JitiConfig(base_policy_path=str(tiny_smolvla), device="cpu", push_to_hub=False)).save_pretrained(
        checkpoint)
    result = subprocess.run(
        [LEROBOT_EVAL, f"--policy.path={checkpoint}", "--policy.critic_ensemble_size=3", "--env.type=jiti_reach",
         "--eval.n_episodes=1", f"--output_dir={tmp_path / 'eval'}"],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=600,
    )
    assert result.returncode == 1
    assert result.stderr.strip().splitlines()[-1] == (
        f"error: the critic of {checkpoint} was trained with other settings than this command gives "
        "(critic_ensemble_size: critic 2 vs this policy 3): remove --policy.critic_ensemble_size (the checkpoint's "
        "own values apply), or train a critic with the settings you want")
    assert "Traceback" not in result.stderr and not (tmp_path / "eval").exists()
