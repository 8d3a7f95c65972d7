"""`lerobot-train` (unchanged) trains the jiti critic; the checkpoint resumes and loads in `lerobot-eval`."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import torch
from lerobot.scripts.lerobot_eval import main as lerobot_eval_main
from lerobot.scripts.lerobot_train import main as lerobot_train_main
from safetensors.torch import load_file

from tests.cli_calls import call_lerobot_script

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[2]
TRAIN_CONFIG = REPO / "policies" / "jiti_critic_train.json"


def run(command: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    return result


def jiti_train_args(base: Path, dataset: Path, tmp_path: Path) -> list[str]:
    """The lerobot-train arguments every run here shares: tiny base, local dataset, offline, CPU."""
    return [
        f"--policy.base_policy_path={base}",
        "--policy.critic_chunk_length=3",
        f"--policy.feature_cache_dir={tmp_path / 'cache'}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        "--dataset.repo_id=local/jiti_synthetic",
        f"--dataset.root={dataset}",
        "--wandb.enable=false",
        "--num_workers=0",
    ]


def test_train_resume_and_evaluate(tiny_smolvla, reward_dataset, tmp_path):
    """Train from the shipped config, resume, evaluate, and check the checkpoint holds the training state."""
    output_dir = tmp_path / "train"
    result = run([
        str(BIN / "lerobot-train"),
        f"--config_path={TRAIN_CONFIG}",  # the shipped config with the paper's settings
        *jiti_train_args(tiny_smolvla, reward_dataset, tmp_path),
        "--policy.optimizer_lr=1e-3",
        f"--output_dir={output_dir}",
        "--batch_size=8",
        "--steps=6",
        "--log_freq=3",
        "--save_freq=6",
    ])
    log = result.stdout + result.stderr
    for diagnostic in ("td_loss", "cql_diff", "bound_rate", "q_data", "q_ood_random", "q_policy", "actor_entropy"):
        assert diagnostic in log
    checkpoint = output_dir / "checkpoints" / "000006" / "pretrained_model"
    first = load_file(checkpoint / "model.safetensors")
    assert any(key.startswith("calql.target_critic.") for key in first)
    assert (checkpoint / "policy_preprocessor.json").is_file()
    card = (checkpoint / "README.md").read_text()  # the model card, readable offline
    assert f"# JITI Elegance Critic for `{tiny_smolvla}`" in card
    assert "mode `jiti`, N = 8" in card and "reward scheme | `segment`" in card
    assert list((tmp_path / "cache").glob("*.safetensors")), "the feature cache was not built"

    # resumed and evaluated in this process (the first run above is the installed script)
    resumed_run = call_lerobot_script(lerobot_train_main, f"--config_path={checkpoint / 'train_config.json'}",
                                      "--resume=true", "--steps=10")
    assert resumed_run.returncode == 0, resumed_run.stderr[-4000:]
    resumed = output_dir / "checkpoints" / "last"
    assert json.loads((resumed / "training_state" / "training_step.json").read_text())["step"] == 10
    second = load_file(resumed / "pretrained_model" / "model.safetensors")
    key = "critic.q_heads.0.0.weight"
    assert not (first[key] == second[key]).all(), "resuming did not keep training the critic"

    eval_dir = tmp_path / "eval"
    evaluated = call_lerobot_script(
        lerobot_eval_main,
        f"--policy.path={resumed / 'pretrained_model'}",
        "--policy.device=cpu",
        f"--policy.stats_dir={eval_dir}",
        "--env.type=jiti_reach",
        "--env.episode_length=20",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=false",
        f"--output_dir={eval_dir}",
    )
    assert evaluated.returncode == 0, evaluated.stderr[-4000:]
    assert json.loads((eval_dir / "eval_info.json").read_text())["overall"]["n_episodes"] == 2
    episodes = [json.loads(line) for line in (eval_dir / "jiti_episodes.jsonl").read_text().splitlines()]
    assert all(len(e["q"]) == e["decisions"] == 2 for e in episodes)


def test_two_processes_share_one_feature_cache(tiny_smolvla, reward_dataset, tmp_path):
    """LeRobot's documented multi-GPU launch, here with 2 CPU processes (gloo): the cache is built once."""
    result = run([
        str(BIN / "accelerate"),
        "launch",
        "--multi_gpu",
        "--num_processes=2",
        "--num_machines=1",
        "--mixed_precision=no",
        "--dynamo_backend=no",
        str(BIN / "lerobot-train"),
        "--policy.type=jiti",
        *jiti_train_args(tiny_smolvla, reward_dataset, tmp_path),
        f"--output_dir={tmp_path / 'train'}",
        "--batch_size=4",
        "--steps=4",
        "--save_freq=4",
    ])
    log = result.stdout + result.stderr
    assert "Effective batch size: 4 x 2 = 8" in log
    assert log.count("jiti feature cache:   0%") == 1, "the feature cache was built more than once"
    assert (tmp_path / "train" / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors").is_file()


def test_a_critic_reading_elapsed_time_trains_and_evaluates_through_the_clis(tiny_smolvla, reward_dataset, tmp_path):
    """`--policy.critic_time_scale` through lerobot-train (the checkpoint keeps it: its Q network reads one input
    more, and its model card says so) and lerobot-eval (full guidance: every decision scored); a scale that is
    not a positive number of steps is refused in one line."""
    output_dir = tmp_path / "train"
    trained = call_lerobot_script(
        lerobot_train_main, "--policy.type=jiti", *jiti_train_args(tiny_smolvla, reward_dataset, tmp_path),
        "--policy.critic_time_scale=20", f"--output_dir={output_dir}", "--batch_size=8", "--steps=2",
        "--save_freq=2")
    assert trained.returncode == 0, trained.stderr[-4000:]
    checkpoint = output_dir / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["critic_time_scale"] == 20
    plain_input = json.loads((checkpoint / "config.json").read_text())["critic_feature_dim"]
    assert load_file(checkpoint / "model.safetensors")["critic.refinement.net.0.weight"].shape == (plain_input + 1,)
    assert "| elapsed-time input | steps since reset / 20.0" in (checkpoint / "README.md").read_text()

    eval_dir = tmp_path / "eval"
    evaluated = call_lerobot_script(
        lerobot_eval_main, f"--policy.path={checkpoint}", "--policy.device=cpu", "--policy.mode=full",
        f"--policy.stats_dir={eval_dir}", "--env.type=jiti_reach", "--env.episode_length=20", "--eval.n_episodes=1",
        "--eval.batch_size=1", "--eval.use_async_envs=false", f"--output_dir={eval_dir}")
    assert evaluated.returncode == 0, evaluated.stderr[-4000:]
    (episode,) = [json.loads(line) for line in (eval_dir / "jiti_episodes.jsonl").read_text().splitlines()]
    assert episode["steps"] == [0, 10] and episode["interventions"] == 2 and all(math.isfinite(q) for q in episode["q"])

    refused = call_lerobot_script(
        lerobot_train_main, "--policy.type=jiti", *jiti_train_args(tiny_smolvla, reward_dataset, tmp_path),
        "--policy.critic_time_scale=-5", f"--output_dir={tmp_path / 'refused'}", "--steps=1")
    assert refused.returncode != 0 and "--policy.critic_time_scale must be a positive number" in refused.stderr


def _readme_command(starts_with: str) -> list[str]:
    """The README's shell command that starts with `starts_with` (backslash continuations joined), as argv."""
    import shlex

    readme = (REPO / "README.md").read_text().splitlines()
    start = next(i for i, line in enumerate(readme) if line.startswith(starts_with))
    lines = [readme[start]]
    while lines[-1].endswith("\\"):
        lines.append(readme[start + len(lines)])
    return shlex.split(" ".join(line.rstrip("\\") for line in lines))


def test_the_readme_critic_training_command_trains_on_the_shipped_sample(tmp_path):
    """The README's own command on a fresh clone: the committed sample, the shipped base, the shipped state
    config; Cal-QL's diagnostics are sane (positive CQL gap, finite TD loss, Q near the MC returns), and the
    feature cache lands in the user's cache, nothing beside or inside the committed dataset."""
    command = _readme_command("lerobot-train --config_path=policies/jiti_critic_train_state.json")
    command = [a for a in command if not a.startswith("--output_dir=")] + [
        f"--output_dir={tmp_path / 'train'}", "--steps=20", "--log_freq=20", "--save_freq=20"]
    fixtures = REPO / "tests" / "fixtures"
    before = sorted(p.relative_to(fixtures) for p in fixtures.rglob("*"))
    result = subprocess.run([str(BIN / command[0]), *command[1:]], capture_output=True, text=True, cwd=REPO,
                            env={**os.environ, "HF_HUB_OFFLINE": "1", "LEROBOT_JITI_CACHE": str(tmp_path / "cache")},
                            timeout=1200)
    assert result.returncode == 0, result.stderr[-4000:]
    (line,) = [line for line in (result.stdout + result.stderr).replace("\r", "\n").splitlines() if " step:20 " in line]
    logged = {key: float(value) for key, value in re.findall(r"(\w+):(-?[\d.]+(?:e-?\d+)?)\b", line)}
    assert logged["cql_diff"] > 0, line  # the base's candidates sampled: no degenerate importance weights
    assert math.isfinite(logged["td_loss"]) and 0 <= logged["q_data"] <= 1 / (1 - 0.98), line
    assert (tmp_path / "train" / "checkpoints" / "000020" / "pretrained_model" / "model.safetensors").is_file()
    assert list((tmp_path / "cache" / "features").glob("libero_elegant_sample-*/*.safetensors"))
    assert sorted(p.relative_to(fixtures) for p in fixtures.rglob("*")) == before  # nothing written there


def _synthetic_branches(path: Path, fingerprint: str, seed: int, count: int = 48) -> None:
    """`count` branch states of the shipped base's shapes (F = 118, 4 candidates of 8 x 7) whose candidates
    ended by a rule of the chunk alone: elegant where its first action row's first value is positive."""
    from tests.critic.test_branch_ranking import write_branch_result

    generator = torch.Generator().manual_seed(seed)
    features, candidates = torch.randn(count, 118, generator=generator), torch.randn(count, 4, 8, 7, generator=generator)
    candidates[:, 0, 0, 0], candidates[:, 1, 0, 0] = 1.0, -1.0  # every state has both outcomes
    elegant = (candidates[:, :, 0, 0] > 0).tolist()
    write_branch_result(path, [[(True, e) for e in row] for row in elegant], features, candidates, fingerprint)


def test_branch_data_teaches_the_critic_to_order_one_states_candidates(tmp_path):
    """`lerobot-train --policy.branch_data`: Cal-QL on the shipped sample plus the ranking loss on branch states
    whose candidates ended by a rule of the chunk; the trained critic orders branch states it never saw by that
    rule (`lerobot-jiti-report branch --rescore`), the one trained without them does not, and the ranking
    diagnostics are logged."""
    from lerobot_jiti.critic.feature_cache import weights_fingerprint
    from lerobot_jiti.report.cli import main as report_main
    from tests.cli_calls import call_main

    base = REPO / "examples" / "checkpoints" / "jiti_libero_elegant" / "base_policy"
    fingerprint = weights_fingerprint(base)
    _synthetic_branches(tmp_path / "train.json", fingerprint, seed=0)
    _synthetic_branches(tmp_path / "held_out.json", fingerprint, seed=1)
    command = [a for a in _readme_command("lerobot-train --config_path=policies/jiti_critic_train_state.json")
               if not a.startswith("--output_dir=")]
    aucs = {}
    for name, extra in {"ranked": [f"--policy.branch_data={tmp_path / 'train.json'}",
                                   "--policy.branch_ranking_weight=10"], "plain": []}.items():
        out = tmp_path / name
        result = subprocess.run([str(BIN / command[0]), *command[1:], *extra, f"--output_dir={out}", "--steps=60",
                                 "--log_freq=60", "--save_freq=60"], capture_output=True, text=True, cwd=REPO,
                                env={**os.environ, "HF_HUB_OFFLINE": "1", "LEROBOT_JITI_CACHE": str(tmp_path / "cache")},
                                timeout=1200)
        assert result.returncode == 0, result.stderr[-4000:]
        log = (result.stdout + result.stderr).replace("\r", "\n")
        (line,) = [line for line in log.splitlines() if " step:60 " in line]
        assert ("ranking_accuracy:" in line) == (name == "ranked"), line
        if name == "ranked":
            assert "Branch ranking data: 48 states whose 4 candidates ended differently" in log
        card = (out / "checkpoints" / "000060" / "pretrained_model" / "README.md").read_text()
        assert ("| within-state ranking | pairwise loss on branching data `train.json` (weight 10.0" in card) == (
            name == "ranked") and ("| within-state ranking | none (Cal-QL alone) |" in card) == (name == "plain")
        rescored = call_main(report_main, "branch", f"--policy.path={out / 'checkpoints' / '000060' / 'pretrained_model'}",
                             f"--rescore={tmp_path / 'held_out.json'}", f"--output={tmp_path / f'{name}.json'}")
        assert rescored.returncode == 0, rescored.stderr
        aucs[name] = json.loads((tmp_path / f"{name}.json").read_text())["statistics"]["overall"]["elegant_success"][
            "auc_within_state"]
    assert aucs["ranked"] > 0.75 and aucs["ranked"] > aucs["plain"] + 0.2, aucs  # measured: 0.82 against 0.44
