"""The critic ranking check: AUC and key windows by hand, and `lerobot-jiti-report rank` on the shipped critic."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_jiti.critic.ranking import auc, key_windows
from lerobot_jiti.report.cli import main as report_main
from tests.cli_calls import call_main

REPORT = str(Path(sys.executable).with_name("lerobot-jiti-report"))
REPO = Path(__file__).resolve().parents[2]
JITI = REPO / "examples" / "checkpoints" / "jiti_libero_elegant"
SAMPLE = REPO / "tests" / "fixtures" / "libero_elegant_sample"  # 6 episodes: T-0 and G-milk, elegant and flawed


def test_auc_by_hand():
    # pairs (3,1) (3,2) (2,1) won, (2,2) tied: (3 + 0.5) / 4
    assert auc(np.array([3.0, 2.0]), np.array([1.0, 2.0])) == pytest.approx(0.875)
    assert auc(np.array([0.0]), np.array([1.0, 2.0])) == 0.0
    assert auc(np.array([]), np.array([1.0])) is None


def test_key_windows_stop_before_the_key_moment_and_keep_chunks_inside_the_episode():
    records = [
        {"episode": 0, "task": "A", "elegant_success": False, "release_step": 20,
         "violations": [{"criterion": "collision_free", "step": 14}, {"criterion": "task_sequence", "step": 10}]},
        {"episode": 1, "task": "A", "elegant_success": True, "release_step": 28, "violations": []},
        {"episode": 2, "task": "A", "elegant_success": False, "release_step": None, "violations": []},  # failed
        {"episode": 3, "task": "A", "elegant_success": False, "release_step": 5,
         "violations": [{"criterion": "collision_free", "step": 0}]},  # nothing before it
    ]
    windows = key_windows(records, {0: 0, 1: 30, 2: 60, 3: 90}, {0: 30, 1: 30, 2: 30, 3: 30}, window=5, chunk_length=4)
    assert [(w.episode, w.label, w.criterion) for w in windows] == [(0, "violation", "task_sequence"),
                                                                   (1, "elegant", None)]
    assert windows[0].starts == (5, 6, 7, 8, 9)  # the first violation (step 10), not the listed first
    assert windows[1].starts == (30 + 23, 30 + 24, 30 + 25, 30 + 26)  # the last chunk ends at the episode's end


def test_rank_cli_on_the_shipped_critic_agrees_with_a_direct_computation(tmp_path):
    output = tmp_path / "rank.json"
    result = subprocess.run([REPORT, "rank", f"--policy.path={JITI}", f"--dataset.root={SAMPLE}", "--window=6",
                             "--batch_size=5", f"--output={output}"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    ranking = json.loads(output.read_text())
    episodes = ranking["episodes"]
    assert [(e["episode"], e["label"]) for e in episodes] == [
        (0, "violation"), (1, "elegant"), (2, "violation"), (3, "elegant"), (4, "violation"), (5, "elegant")]
    assert all(e["frames"] == 6 for e in episodes)
    for task, figures in ranking["tasks"].items():
        q = {label: [e["mean_q"] for e in episodes if e["task"] == task and e["label"] == label]
             for label in ("elegant", "violation")}
        assert figures["auc"] == auc(np.array(q["elegant"]), np.array(q["violation"]))
    assert ranking["tasks"]["T-0"]["episodes_elegant"] == 1 and ranking["tasks"]["T-0"]["episodes_violation"] == 2
    assert "| overall | 3 | 3 |" in result.stdout
    # per criterion: its violation episodes against the elegant episodes of the same tasks
    assert (ranking["criteria"]["collision_free"]["episodes_violation"],
            ranking["criteria"]["collision_free"]["episodes_elegant"]) == (1, 1)  # episode 2, T-0's one elegant
    assert (ranking["criteria"]["task_sequence"]["episodes_violation"],
            ranking["criteria"]["task_sequence"]["episodes_elegant"]) == (2, 3)  # T-0 and G-milk

    # episode 2 (collision at step 122), recomputed one frame at a time without the ranking module
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from torch.utils.data import default_collate

    from lerobot_jiti.policies.jiti.base_loading import load_processors
    from lerobot_jiti.lerobot_compat import normalize_actions
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    policy = JitiPolicy.from_pretrained(JITI).eval()
    preprocessor, _ = load_processors(JITI / "base_policy", device="cpu")
    dataset = LeRobotDataset("local/sample", root=SAMPLE)
    start = int(dataset.meta.episodes["dataset_from_index"][2])
    k = policy.config.critic_chunk_length
    values = []
    for t in range(122 - 6, 122):
        frame = start + t
        batch = preprocessor(default_collate([dataset[frame]]))
        chunk = torch.stack([dataset[frame + i]["action"] for i in range(k)])
        assert all(int(dataset[frame + i]["episode_index"]) == 2 for i in range(k))
        chunk = normalize_actions(preprocessor, chunk)[None, None]
        with torch.no_grad():
            values.append(float(policy.critic.score(policy.features.of_frame(batch), chunk)[0, 0]))
    assert episodes[2]["mean_q"] == pytest.approx(np.mean(values), abs=1e-5)


def test_rank_cli_refuses_a_dataset_without_verdicts(tmp_path):
    result = call_main(report_main, "rank", f"--policy.path={JITI}", f"--dataset.root={tmp_path}")  # the installed one: above
    assert result.returncode == 2 and "needs the monitors' verdicts per episode" in result.stderr


@pytest.mark.parametrize("time_scale", [None, 24.0], ids=["features", "features+elapsed-time"])
def test_ranked_chunks_are_scored_as_training_scores_them(time_scale, tiny_smolvla, reward_dataset, tmp_path):
    """critic_values (what `rank` reports) gives each recorded chunk the Q that critic training computes for the
    same frame and chunk: the same features and, for a critic with the elapsed-time input, the same time."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_jiti.critic.ranking import critic_values
    from lerobot_jiti.policies.jiti.base_loading import load_processors
    from tests.policies.test_critic_training import REPO_ID, make_policy, training_batch

    policy = make_policy(tiny_smolvla, reward_dataset, tmp_path / "cache", critic_time_scale=time_scale).eval()
    batch = training_batch(policy, reward_dataset, batch_size=96)
    transitions = policy.training_data.transitions(batch)
    inside = transitions.has_next  # chunks that lie inside their episode, as rank's windows do
    trained = policy.critic.score(transitions.features[inside], transitions.actions[inside].unsqueeze(1))[:, 0]
    preprocessor, _ = load_processors(tiny_smolvla, device="cpu")
    starts = batch["index"].long()[inside].tolist()
    ranked = critic_values(policy, preprocessor, LeRobotDataset(REPO_ID, root=reward_dataset), starts)
    torch.testing.assert_close(torch.tensor([ranked[s] for s in starts]), trained, atol=1e-4, rtol=1e-4)
