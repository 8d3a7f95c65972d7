"""Teach the critic to order ONE state's candidates by how they ended: a within-state ranking loss on branching data.

Cal-QL sees one recorded chunk per state, so nothing in it compares the chunks the base proposes at one state:
its conservative term pushes their Q down as a class (the branching check measured a within-state AUC of 0.47
and a spread of 0.067 among a state's 8 candidates). `lerobot-jiti-report branch --env.init_states=false` runs
the comparison JITI needs in simulation, on layouts the evaluation never uses: at each branch state it records
the critic's input s (F,), the base's N candidates A_1..A_N (N, H, D) and how each ended when executed and
finished by the base. Here those records become groups, and a pairwise loss orders Q within each group:

    grade_i = task_success_i + elegant_success_i          (0 failed, 1 succeeded inelegantly, 2 elegant)
    L_rank  = mean_e mean_{g, (i, j): grade_gi > grade_gj}  softplus(-(Q_e(s_g, A_gi) - Q_e(s_g, A_gj)) / T)

RankNet's logistic pairwise loss (Burges et al., "Learning to Rank using Gradient Descent", ICML 2005) for every
Q head e; the temperature T is in Q's units (a difference of T is ordered with probability 0.73). Each outcome is
one sampled continuation, so a pair's label is a draw of which candidate has the better chance, and the logistic
loss is the likelihood of those draws. Only groups whose candidates ended differently have pairs, so only they
are kept. The policy adds `branch_ranking_weight * L_rank` to Cal-QL's loss (`modeling_jiti.JitiPolicy.forward`)
and logs ranking_loss, ranking_accuracy (pairs the ensemble minimum, which selection uses, orders right; ties
half) and ranking_q_spread.

The features are the base's: they are only meaningful to a critic over the same base, so a branching result
records its base's `weights_fingerprint` and training refuses data from another base.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor


@dataclass(frozen=True)
class BranchGroups:
    """The mixed branches of one or more branching results, as tensors.

    Attributes:
        features: (G, F) the critic's input at each branch state.
        candidates: (G, N, K, D) the base's normalized candidates there, cut to the critic's K rows.
        grades: (G, N) how each ended: 0 failed, 1 succeeded inelegantly, 2 elegant.
    """

    features: Tensor
    candidates: Tensor
    grades: Tensor

    @property
    def num_groups(self) -> int:
        return int(self.features.shape[0])

    @property
    def num_pairs(self) -> int:
        """Ordered pairs (i, j) with grade_i > grade_j over all groups."""
        return int((self.grades[:, :, None] > self.grades[:, None, :]).sum())

    def sample(self, batch_size: int, device: torch.device | str, generator: torch.Generator | None = None
               ) -> "BranchGroups":
        """`batch_size` groups drawn uniformly with replacement (the global torch RNG without `generator`, which
        lerobot-train seeds), moved to `device`."""
        rows = torch.randint(self.num_groups, (batch_size,), generator=generator)
        return BranchGroups(self.features[rows].to(device), self.candidates[rows].to(device),
                            self.grades[rows].to(device))


def outcome_grade(task_success: bool, elegant_success: bool) -> int:
    """0 failed, 1 succeeded inelegantly, 2 succeeded elegantly (an elegant success is always a success)."""
    return int(task_success) + int(task_success and elegant_success)


def read_branch_groups(paths: list[Path], base_fingerprint: str, feature_dim: int, action_dim: int,
                       chunk_length: int) -> BranchGroups:
    """The mixed branches of `lerobot-jiti-report branch --output` results (their JSON and the inputs file beside
    it), checked against the critic they will train: the same base (`weights_fingerprint`), F, D and H >= K."""
    from lerobot_jiti.critic.branching import branch_key, read_branch_result

    features, candidates, grades = [], [], []
    for path in paths:
        result, inputs = read_branch_result(Path(path), base_fingerprint, "--policy.branch_data")
        for record in result["branches"]:
            grade = torch.tensor([outcome_grade(o["task_success"], o["elegant_success"]) for o in record["outcomes"]])
            if int(grade.min()) == int(grade.max()):
                continue  # every candidate ended alike: no pair to learn from
            key = branch_key(record["task"], record["init_state"], record["step"])
            feature, chunk = inputs[f"{key}/features"], inputs[f"{key}/candidates"]
            if feature.shape != (feature_dim,):
                raise ValueError(f"--policy.branch_data {path}: branch {key} has features of shape "
                                 f"{tuple(feature.shape)}, this critic reads ({feature_dim},)")
            if chunk.ndim != 3 or chunk.shape[2] != action_dim or chunk.shape[1] < chunk_length:
                raise ValueError(f"--policy.branch_data {path}: branch {key} has candidates of shape "
                                 f"{tuple(chunk.shape)}, this critic scores (N, >={chunk_length}, {action_dim})")
            features.append(feature.float())
            candidates.append(chunk[:, :chunk_length].float())
            grades.append(grade)
    if not features:
        raise ValueError(f"--policy.branch_data {[str(p) for p in paths]} holds no branch whose candidates ended "
                         "differently, so there is nothing to rank: branch more states")
    sizes = {len(g) for g in grades}
    if len(sizes) > 1:
        raise ValueError(f"--policy.branch_data mixes branches of {sorted(sizes)} candidates: use results "
                         "branched with one --num_candidates")
    return BranchGroups(torch.stack(features), torch.stack(candidates), torch.stack(grades))


def ranking_loss(q: Tensor, grades: Tensor, temperature: float) -> tuple[Tensor, dict[str, float]]:
    """The within-state pairwise loss (see the module docstring) and its diagnostics.

    Args:
        q: (E, G, N) every head's Q of every group's candidates.
        grades: (G, N) the candidates' outcome grades.
        temperature: T, in Q's units.

    Returns:
        the loss (mean over heads and ordered pairs) and ranking_loss, ranking_accuracy, ranking_pairs,
        ranking_q_spread (mean over groups of max - min of the ensemble minimum).
    """
    better = grades[:, :, None] > grades[:, None, :]  # (G, N, N): pair (i, j) with i ended better than j
    pairs = int(better.sum())
    if pairs == 0:
        raise ValueError("ranking_loss got groups whose candidates all ended alike: no pair to rank")
    difference = q[:, :, :, None] - q[:, :, None, :]  # (E, G, N, N) Q_i - Q_j
    loss = F.softplus(-difference / temperature)[:, better].mean()
    selected = q.min(dim=0).values  # (G, N) what selection ranks by
    ordered = selected[:, :, None] - selected[:, None, :]
    accuracy = ((ordered > 0).float() + 0.5 * (ordered == 0).float())[better].mean()
    spread = (selected.max(dim=1).values - selected.min(dim=1).values).mean()
    return loss, {"ranking_loss": float(loss.detach()), "ranking_accuracy": float(accuracy),
                  "ranking_pairs": float(pairs), "ranking_q_spread": float(spread.detach())}
