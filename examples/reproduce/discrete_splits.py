"""How often one state's candidates disagree on a discrete action (a gripper), and which side the executed chunk takes.

A consensus rule (the medoid) executes what most of the N candidates do. Where only a minority of the base's samples
release the gripper at each decision, it keeps holding at every one, and the base's own sample (candidate 0) would
have released at some of them. This runs the unchanged `lerobot-eval` in this process (every argument after `--`
is lerobot-eval's), reads each decision's candidates from the policy's `last_decision`, and counts, for action
dimension DIM at the chunk's first executed step: decisions whose candidates lie on both sides of 0 (normalized
units), and at those, how often the executed chunk and candidate 0 take the minority side.

    python examples/reproduce/discrete_splits.py --dim 6 --output splits.json -- \\
        --policy.path=outputs/reproduce60k/jiti_segment --policy.mode=full --policy.selection=medoid \\
        --env.type=libero_elegant --env.task=libero_elegant_unseen --env.task_ids=[2] --env.obs_type=state \\
        --eval.n_episodes=10 --eval.batch_size=10 --eval.use_async_envs=false --seed=1000 --output_dir=/tmp/splits

All N candidates are decoded at every decision only in mode full or with default_chunk=medoid; in mode jiti with
the base's own default chunk, a decision that decodes candidate 0 alone is not counted.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import torch

from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy


def split_summary(decisions: list[dict]) -> dict:
    """Counts over recorded decisions, each {"sides": [bool per candidate], "chosen": int} (True = above 0)."""
    split = [d for d in decisions if 0 < sum(d["sides"]) < len(d["sides"])]
    summary = {"decisions": len(decisions), "split": len(split), "by_majority_side": {}}
    for majority in (True, False):
        group = [d for d in split if (2 * sum(d["sides"]) > len(d["sides"])) == majority]
        summary["by_majority_side"]["above_0" if majority else "at_or_below_0"] = {
            "decisions": len(group),
            "executed_minority": sum(d["sides"][d["chosen"]] != majority for d in group),
            "candidate_0_minority": sum(d["sides"][0] != majority for d in group),
        }
    return summary


def main(argv: list[str] | None = None) -> dict:
    """Run lerobot-eval with the recording hook; returns (and prints, and writes to --output) the counts."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dim", type=int, required=True, help="the discrete action dimension (LIBERO's gripper: 6)")
    parser.add_argument("--output", type=Path, required=True, help="JSON file for the counts and every decision")
    parser.add_argument("eval_args", nargs=argparse.REMAINDER, help="-- then lerobot-eval's own arguments")
    args = parser.parse_args(argv)
    eval_args = args.eval_args[1:] if args.eval_args[:1] == ["--"] else args.eval_args
    if not eval_args:
        parser.error("give lerobot-eval's arguments after --, e.g. -- --policy.path=... --env.type=libero_elegant")
    logging.basicConfig(level=logging.INFO)

    decisions: list[dict] = []
    decide = JitiPolicy._decide

    def recording_decide(policy: JitiPolicy, batch: dict) -> torch.Tensor:
        chunk = decide(policy, batch)
        decision = policy.last_decision
        if decision.candidates.shape[1] > 1:  # all N decoded: a choice among them was possible
            sides = decision.candidates[:, :, 0, args.dim] > 0  # (B, N) at the first executed step
            for row in range(sides.shape[0]):
                decisions.append({"sides": sides[row].tolist(), "chosen": int(decision.chosen_index[row])})
        return chunk

    from lerobot.scripts.lerobot_eval import main as lerobot_eval_main

    argv_before = sys.argv
    JitiPolicy._decide = recording_decide
    try:  # lerobot-eval reads its arguments from sys.argv
        sys.argv = ["lerobot-eval", *eval_args]
        lerobot_eval_main()
    finally:
        JitiPolicy._decide, sys.argv = decide, argv_before
    summary = {"dim": args.dim, "eval_args": eval_args, **split_summary(decisions), "records": decisions}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(summary, indent=1))
    print(json.dumps({k: v for k, v in summary.items() if k != "records"}, indent=1))
    return summary


if __name__ == "__main__":
    main()
