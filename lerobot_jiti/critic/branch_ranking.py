"""Teach the critic to order ONE state's candidates by how they ended: a within-state ranking loss on branching data.

Cal-QL sees one recorded chunk per state, so nothing in it compares the chunks the base proposes at one state:
its conservative term pushes their Q down as a class (the branching check measured a within-state AUC of 0.47
and a spread of 0.067 among a state's 8 candidates). `lerobot-jiti-report branch --env.init_states=false` runs
the comparison JITI needs in simulation, on layouts the evaluation never uses: at each branch state it records
the critic's input s (F,), the base's N candidates A_1..A_N (N, H, D) and how each ended when executed and
finished by the base. Here those records become groups, and a pairwise loss orders Q within each group:

    grade = task_success + elegant_success               (0 failed, 1 succeeded inelegantly, 2 elegant)
    P_gij = P(grade of a draw of i > one of j) + P(equal) / 2   over candidate i's and j's continuations
    L_rank = mean_e mean_{g, (i, j): P_gij > 1/2}  BCE(sigmoid((Q_e(s_g, A_gi) - Q_e(s_g, A_gj)) / T), P_gij)

RankNet's pairwise cross-entropy (Burges et al., "Learning to Rank using Gradient Descent", ICML 2005) with its
target probabilities P_gij, for every Q head e; the temperature T is in Q's units (a difference of T is ordered
with probability 0.73). With one continuation per candidate P is 0, 1/2 or 1, the kept pairs have P = 1 and the
loss is softplus(-(Q_i - Q_j) / T): a pair's label is then one draw of which candidate has the better chance.
`lerobot-jiti-report branch --repeats R` continues every candidate R times, so P becomes the empirical chance
over R x R draws and a pair decided by a lucky draw pulls its Q apart less. Each ordered pair is counted once
(P_gij > 1/2; its mirror P_gji = 1 - P_gij carries the same information); only groups with such a pair are
kept. The policy adds `branch_ranking_weight * L_rank` to Cal-QL's loss (`modeling_jiti.JitiPolicy.forward`) and
logs ranking_loss, ranking_accuracy (pairs the ensemble minimum, which selection uses, orders right; ties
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
        preference: (G, N, N) P_gij, the chance that candidate i ends better than candidate j (`preference`).
    """

    features: Tensor
    candidates: Tensor
    preference: Tensor

    @property
    def num_groups(self) -> int:
        return int(self.features.shape[0])

    @property
    def num_candidates(self) -> int:
        return int(self.preference.shape[1])

    @property
    def num_pairs(self) -> int:
        """Ordered pairs (i, j) with P_ij > 1/2 over all groups: the pairs the loss orders."""
        return int((self.preference > 0.5).sum())

    def sample(self, batch_size: int, device: torch.device | str, generator: torch.Generator | None = None
               ) -> "BranchGroups":
        """`batch_size` groups drawn uniformly with replacement (the global torch RNG without `generator`, which
        lerobot-train seeds), moved to `device`."""
        rows = torch.randint(self.num_groups, (batch_size,), generator=generator)
        return BranchGroups(self.features[rows].to(device), self.candidates[rows].to(device),
                            self.preference[rows].to(device))


def outcome_grade(task_success: bool, elegant_success: bool) -> int:
    """0 failed, 1 succeeded inelegantly, 2 succeeded elegantly (an elegant success is always a success)."""
    return int(task_success) + int(task_success and elegant_success)


def preference(grades: Tensor) -> Tensor:
    """(N, N) P_ij = P(a draw of candidate i's grade > one of j's) + P(equal) / 2 from grades (N, R), each
    candidate's R continuations' outcome grades (`outcome_grade`), draws of i and j paired all R x R ways."""
    # in integers, 2 x the winning draw pairs: a tie of i and j comes out exactly 1/2, never 1/2 + rounding
    counts = torch.stack([(grades == grade).sum(dim=1) for grade in range(3)], dim=1)  # (N, 3)
    above = torch.tensor([[2 * int(a > b) + int(a == b) for b in range(3)] for a in range(3)])
    wins = counts @ above @ counts.T  # (N, N)
    return (wins.double() / (2 * grades.shape[1] ** 2)).float()


def read_branch_groups(paths: list[Path], base_fingerprint: str, feature_dim: int, action_dim: int,
                       chunk_length: int) -> BranchGroups:
    """The mixed branches of `lerobot-jiti-report branch --output` results (their JSON and the inputs file beside
    it), checked against the critic they will train: the same base (`weights_fingerprint`), F, D and H >= K."""
    from lerobot_jiti.critic.branching import branch_key, read_branch_result, read_branches

    features, candidates, preferences = [], [], []
    for path in paths:
        result, inputs = read_branch_result(Path(path), base_fingerprint, "--policy.branch_data")
        for branch in read_branches(result["branches"]):
            key = branch_key(branch.task, branch.init_state, branch.step)
            draws = {len(o.continuations) for o in branch.outcomes}
            if len(draws) > 1:
                raise ValueError(f"--policy.branch_data {path}: branch {key} continued its candidates "
                                 f"{sorted(draws)} times, not one count for all: the file was edited; branch again")
            grades = torch.tensor([[outcome_grade(c.task_success, c.elegant_success) for c in o.continuations]
                                   for o in branch.outcomes])  # (N, R)
            chances = preference(grades)
            if not bool((chances > 0.5).any()):
                continue  # every candidate ended alike: no pair to learn from
            feature, chunk = inputs[f"{key}/features"], inputs[f"{key}/candidates"]
            if feature.shape != (feature_dim,):
                raise ValueError(f"--policy.branch_data {path}: branch {key} has features of shape "
                                 f"{tuple(feature.shape)}, this critic reads ({feature_dim},)")
            if chunk.ndim != 3 or chunk.shape[2] != action_dim or chunk.shape[1] < chunk_length:
                raise ValueError(f"--policy.branch_data {path}: branch {key} has candidates of shape "
                                 f"{tuple(chunk.shape)}, this critic scores (N, >={chunk_length}, {action_dim})")
            features.append(feature.float())
            candidates.append(chunk[:, :chunk_length].float())
            preferences.append(chances)
    if not features:
        raise ValueError(f"--policy.branch_data {[str(p) for p in paths]} holds no branch whose candidates ended "
                         "differently, so there is nothing to rank: branch more states")
    sizes = {len(p) for p in preferences}
    if len(sizes) > 1:
        raise ValueError(f"--policy.branch_data mixes branches of {sorted(sizes)} candidates: use results "
                         "branched with one --num_candidates")
    return BranchGroups(torch.stack(features), torch.stack(candidates), torch.stack(preferences))


def ranking_loss(q: Tensor, preference: Tensor, temperature: float) -> tuple[Tensor, dict[str, float]]:
    """The within-state pairwise loss (see the module docstring) and its diagnostics.

    Args:
        q: (E, G, N) every head's Q of every group's candidates.
        preference: (G, N, N) P_gij, the chance that candidate i ends better than j (`preference`).
        temperature: T, in Q's units.

    Returns:
        the loss (mean over heads and the ordered pairs P_gij > 1/2) and ranking_loss, ranking_accuracy (of those
        pairs, each counted once), ranking_pairs, ranking_q_spread (mean over groups of max - min of the ensemble
        minimum).
    """
    better = preference > 0.5  # (G, N, N): pair (i, j) with i the likelier to end better
    pairs = int(better.sum())
    if pairs == 0:
        raise ValueError("ranking_loss got groups whose candidates all ended alike: no pair to rank")
    difference = q[:, :, :, None] - q[:, :, None, :]  # (E, G, N, N) Q_i - Q_j
    target = preference.to(difference.dtype).expand_as(difference)
    # BCE(sigmoid(d / T), P) = P softplus(-d / T) + (1 - P) softplus(d / T): softplus(-d / T) when P = 1
    cross_entropy = target * F.softplus(-difference / temperature) + (1 - target) * F.softplus(difference / temperature)
    loss = cross_entropy[:, better].mean()
    selected = q.min(dim=0).values  # (G, N) what selection ranks by
    ordered = selected[:, :, None] - selected[:, None, :]
    accuracy = ((ordered > 0).float() + 0.5 * (ordered == 0).float())[better].mean()
    spread = (selected.max(dim=1).values - selected.min(dim=1).values).mean()
    return loss, {"ranking_loss": float(loss.detach()), "ranking_accuracy": float(accuracy),
                  "ranking_pairs": float(pairs), "ranking_q_spread": float(spread.detach())}
