"""examples/reproduce/discrete_splits.py: the counts by hand, and a lerobot-eval run recorded through it."""

from __future__ import annotations

import json

from examples.reproduce.discrete_splits import main, split_summary
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy


def test_split_counts_by_hand():
    decisions = [
        {"sides": [True] * 4, "chosen": 2},  # not split
        {"sides": [False, True, True, True], "chosen": 1},  # most above 0; candidate 0 in the minority, not executed
        {"sides": [True, True, True, False], "chosen": 3},  # most above 0; the minority executed
        {"sides": [False, False, False, True], "chosen": 0},  # most at or below 0
        {"sides": [True, True, False, False], "chosen": 0},  # a tie is no majority above 0
    ]
    assert split_summary(decisions) == {
        "decisions": 5, "split": 4,
        "by_majority_side": {"above_0": {"decisions": 2, "executed_minority": 1, "candidate_0_minority": 1},
                             "at_or_below_0": {"decisions": 2, "executed_minority": 1, "candidate_0_minority": 1}}}


def test_a_recorded_lerobot_eval_run(tiny_smolvla, tmp_path):
    decide = JitiPolicy._decide
    summary = main(["--dim", "0", "--output", str(tmp_path / "splits.json"), "--",
                    "--policy.type=jiti", f"--policy.base_policy_path={tiny_smolvla}", "--policy.device=cpu",
                    "--policy.mode=full", "--policy.num_candidates=4", "--policy.selection=medoid",
                    f"--policy.stats_dir={tmp_path}", "--env.type=jiti_reach", "--env.episode_length=20",
                    "--eval.n_episodes=2", "--eval.batch_size=2", "--eval.use_async_envs=false", "--seed=1000",
                    f"--output_dir={tmp_path / 'eval'}"])
    assert JitiPolicy._decide is decide  # the hook is removed after the run
    records = summary["records"]
    assert len(records) == 4 and all(len(r["sides"]) == 4 for r in records)  # 2 episodes x 2 decisions, N = 4
    logged = [json.loads(line) for line in (tmp_path / "jiti_episodes.jsonl").read_text().splitlines()]
    assert sorted(r["chosen"] for r in records) == sorted(i for e in logged for i in e["chosen_index"])
    assert json.loads((tmp_path / "splits.json").read_text())["split"] == summary["split"] == split_summary(records)["split"]
