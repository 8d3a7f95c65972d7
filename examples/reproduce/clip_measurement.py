"""Joint vs separate gradient-norm clipping of Cal-QL's critic and auxiliary actor (issue 23, item 6).

lerobot-train clips one gradient norm over every trained parameter (the paper: 0.5). The auxiliary actor's loss
never reaches the critic's weights, but its gradient counts toward that norm, so it can shrink the critic's step.
This trains the critic of tests/critic/test_calql.py's synthetic ranking task (chunk reward exp(-|A - A*(s)|^2),
mixed-quality behaviour data, `policy_samples=actor`, Adam) both ways, three seeds each, and prints per run the
pairwise ranking accuracy on held-out chunk pairs, the mean factor the clip scaled the critic's gradient by, and
the actor's share of the total gradient norm; then the mean accuracy per way. One JSON object per line.

    python examples/reproduce/clip_measurement.py --clip 0.5
"""

import json
import statistics

import torch

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.critic.calql import CalQL, CalQLSettings
from lerobot_jiti.critic.networks import EleganceCritic
from lerobot_jiti.testing.ranking_task import SyntheticRankingTask


def run(seed: int, separate: bool, clip: float, steps: int) -> dict:
    """One critic trained with the joint clip (`separate=False`, lerobot-train's) or one clip per component."""
    torch.manual_seed(seed)
    task = SyntheticRankingTask()
    critic = EleganceCritic(task.feature_dim, task.action_dim, task.chunk_length, hidden_dims=(64, 64),
                            state_embedding_dim=64)
    settings = CalQLSettings(discount=0.9, critic_chunk_length=task.chunk_length, cql_alpha=0.5, cql_num_samples=4,
                             policy_samples="actor")
    calql = CalQL(critic, settings, actor_hidden_dims=(64,))
    calql.box.set(task.actions.amin(dim=0), task.actions.amax(dim=0))
    critic_params = list(critic.parameters())  # Q heads and state embedding
    actor_params = list(calql.actor.parameters())  # network and temperature
    optimizer = torch.optim.Adam([*critic_params, *actor_params], lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    critic_scale, actor_share = [], []
    for _ in range(steps):
        loss, _ = calql.loss(critic, task.batch(generator, base_candidates=0), generator)
        optimizer.zero_grad()
        loss.backward()
        critic_norm = _norm(critic_params)
        actor_norm = _norm(actor_params)
        total = (critic_norm**2 + actor_norm**2) ** 0.5
        actor_share.append(actor_norm / total)
        if separate:
            torch.nn.utils.clip_grad_norm_(critic_params, clip)
            torch.nn.utils.clip_grad_norm_(actor_params, clip)
            critic_scale.append(min(1.0, clip / critic_norm))
        else:
            torch.nn.utils.clip_grad_norm_(critic_params + actor_params, clip)
            critic_scale.append(min(1.0, clip / total))
        optimizer.step()
        calql.soft_update(critic, 5e-3)
    return {"seed": seed, "separate": separate, "accuracy": round(task.pairwise_accuracy(critic), 4),
            "critic_clip_scale_mean": round(statistics.mean(critic_scale), 4),
            "actor_share_of_grad_norm": round(statistics.mean(actor_share), 4)}


def _norm(parameters: list[torch.nn.Parameter]) -> float:
    grads = [p.grad for p in parameters if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads])))


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(prog="clip_measurement.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--clip", type=float, default=0.5, help="the gradient-norm clip (the paper's 0.5)")
    parser.add_argument("--steps", type=int, default=600, help="critic updates per run (the ranking test's 600)")
    parser.add_argument("--seeds", type=int, default=3, help="runs per way, seeds 0 .. seeds-1")
    args = parser.parse_args(argv)
    clip = args.clip
    rows = [run(seed, separate, clip, args.steps) for seed in range(args.seeds) for separate in (False, True)]
    for row in rows:
        print(json.dumps(row))
    for separate in (False, True):
        acc = [r["accuracy"] for r in rows if r["separate"] == separate]
        print(json.dumps({"separate": separate, "clip": clip, "accuracy_mean": round(statistics.mean(acc), 4),
                          "accuracy": acc}))


if __name__ == "__main__":
    main()
