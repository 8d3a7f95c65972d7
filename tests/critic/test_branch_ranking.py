"""The within-state ranking loss on branching data (`critic/branch_ranking.py`): by hand, and its data reader."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from lerobot_jiti.critic.branch_ranking import BranchGroups, outcome_grade, ranking_loss, read_branch_groups
from lerobot_jiti.critic.branching import Branch, CandidateOutcome, _result, branch_inputs_path, branch_key

FINGERPRINT = "f" * 64


def write_branch_result(path: Path, outcomes: list[list[tuple[bool, bool]]], features: torch.Tensor,
                        candidates: torch.Tensor, fingerprint: str = FINGERPRINT) -> None:
    """A `lerobot-jiti-report branch --output` result of len(outcomes) branches of task T-0 (init state b, step 8):
    branch b's candidates (N, H, D) = candidates[b] ended as outcomes[b] ((task_success, elegant) per candidate)."""
    branches = [Branch("T-0", b, 8, tuple(CandidateOutcome(i, 0.0, success, elegant, 100, ())
                                          for i, (success, elegant) in enumerate(ended)))
                for b, ended in enumerate(outcomes)]
    settings = {"policy": "synthetic", "suite": "libero_elegant", "seed": 0, "branch_steps": [8],
                "num_candidates": len(outcomes[0]), "episode_length": None}
    result = _result(settings, fingerprint, [["T-0", b] for b in range(len(outcomes))], branches)
    path.write_text(json.dumps(result))
    inputs = {}
    for b in range(len(outcomes)):
        inputs[f"{branch_key('T-0', b, 8)}/features"] = features[b].contiguous()
        inputs[f"{branch_key('T-0', b, 8)}/candidates"] = candidates[b].contiguous()
    save_file(inputs, str(branch_inputs_path(path)))


def test_grades_order_elegant_above_inelegant_success_above_failure():
    assert [outcome_grade(False, False), outcome_grade(True, False), outcome_grade(True, True)] == [0, 1, 2]
    assert outcome_grade(False, True) == 0  # no elegance without success


def test_loss_and_diagnostics_by_hand():
    grades = torch.tensor([[2, 0, 1]])
    q = torch.tensor([[[1.0, 0.0, 0.5]], [[0.0, 1.0, 0.5]]])  # two heads (E, G, N) = (2, 1, 3)
    loss, info = ranking_loss(q, grades, temperature=0.5)
    # pairs (0 > 1), (0 > 2), (2 > 1); Q differences of head 0: 1, 0.5, 0.5; of head 1: -1, -0.5, -0.5
    softplus = lambda x: math.log1p(math.exp(x))  # noqa: E731
    expected = (softplus(-2) + 2 * softplus(-1) + softplus(2) + 2 * softplus(1)) / 6
    assert loss.item() == pytest.approx(expected, rel=1e-6)
    # selection ranks by the minimum over heads: [0, 0, 0.5] -> (0>1) tie, (0>2) wrong, (2>1) right
    assert info["ranking_accuracy"] == pytest.approx((0.5 + 0 + 1) / 3)
    assert info["ranking_pairs"] == 3 and info["ranking_q_spread"] == pytest.approx(0.5)


def test_the_gradient_raises_the_better_candidate_and_lowers_the_worse():
    q = torch.zeros(1, 1, 2, requires_grad=True)
    loss, _ = ranking_loss(q, torch.tensor([[0, 2]]), temperature=0.1)
    loss.backward()
    assert q.grad[0, 0, 1] < 0 < q.grad[0, 0, 0]  # descending the loss lifts candidate 1, which ended elegant


def test_groups_whose_candidates_ended_alike_are_refused():
    with pytest.raises(ValueError, match="no pair to rank"):
        ranking_loss(torch.zeros(1, 2, 3), torch.ones(2, 3, dtype=torch.long), temperature=1.0)


def test_the_reader_keeps_mixed_branches_cut_to_k_and_checks_the_critic(tmp_path):
    path = tmp_path / "branch.json"
    features, candidates = torch.randn(3, 5), torch.randn(3, 2, 4, 7)
    write_branch_result(path, [[(True, True), (False, False)], [(True, False), (True, False)],
                               [(True, False), (True, True)]], features, candidates)
    groups = read_branch_groups([path], FINGERPRINT, feature_dim=5, action_dim=7, chunk_length=3)
    assert groups.num_groups == 2  # the second branch ended alike
    torch.testing.assert_close(groups.features, features[[0, 2]])
    torch.testing.assert_close(groups.candidates, candidates[[0, 2], :, :3])
    assert groups.grades.tolist() == [[2, 0], [1, 2]] and groups.num_pairs == 2
    drawn = groups.sample(5, "cpu", torch.Generator().manual_seed(0))
    assert isinstance(drawn, BranchGroups) and drawn.features.shape == (5, 5) and drawn.candidates.shape == (5, 2, 3, 7)
    with pytest.raises(ValueError, match="was branched over another base policy"):
        read_branch_groups([path], "0" * 64, 5, 7, 3)
    with pytest.raises(ValueError, match=r"features of shape \(5,\), this critic reads \(6,\)"):
        read_branch_groups([path], FINGERPRINT, 6, 7, 3)
    with pytest.raises(ValueError, match=r"this critic scores \(N, >=5, 7\)"):
        read_branch_groups([path], FINGERPRINT, 5, 7, 5)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_branch_groups([tmp_path / "missing.json"], FINGERPRINT, 5, 7, 3)
    (tmp_path / "episodes.json").write_text("[]")
    with pytest.raises(ValueError, match="is not a `lerobot-jiti-report branch` result"):
        read_branch_groups([tmp_path / "episodes.json"], FINGERPRINT, 5, 7, 3)
    branch_inputs_path(path).unlink()
    with pytest.raises(ValueError, match="has no critic inputs beside it"):
        read_branch_groups([path], FINGERPRINT, 5, 7, 3)


def test_a_result_without_mixed_branches_is_refused(tmp_path):
    path = tmp_path / "branch.json"
    write_branch_result(path, [[(False, False), (False, False)]], torch.randn(1, 5), torch.randn(1, 2, 4, 7))
    with pytest.raises(ValueError, match="holds no branch whose candidates ended differently"):
        read_branch_groups([path], FINGERPRINT, 5, 7, 3)
