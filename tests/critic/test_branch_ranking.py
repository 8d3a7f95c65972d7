"""The within-state ranking loss on branching data (`critic/branch_ranking.py`): by hand, and its data reader."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from lerobot_jiti.critic.branch_ranking import (
    BranchGroups,
    outcome_grade,
    preference,
    ranking_loss,
    read_branch_groups,
)
from lerobot_jiti.critic.branching import (
    Branch,
    CandidateOutcome,
    Continuation,
    _result,
    branch_inputs_path,
    branch_key,
)

FINGERPRINT = "f" * 64


def _outcome(index: int, ended: tuple[bool, bool] | list[tuple[bool, bool]]) -> CandidateOutcome:
    """One candidate that ended as `ended`: (task_success, elegant), or a list of them, one per continuation."""
    draws = ended if isinstance(ended, list) else [ended]
    (success, elegant), *further = draws
    return CandidateOutcome(index, 0.0, success, elegant, 100, (),
                            tuple(Continuation(s, e, 100, ()) for s, e in further))


def write_branch_result(path: Path, outcomes: list[list], features: torch.Tensor,
                        candidates: torch.Tensor, fingerprint: str = FINGERPRINT) -> None:
    """A `lerobot-jiti-report branch --output` result of len(outcomes) branches of task T-0 (init state b, step 8):
    branch b's candidates (N, H, D) = candidates[b] ended as outcomes[b] ((task_success, elegant) per candidate, or
    a list of them per candidate continued several times)."""
    branches = [Branch("T-0", b, 8, tuple(_outcome(i, candidate) for i, candidate in enumerate(ended)))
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


def _one_draw(grades: list[list[int]]) -> torch.Tensor:
    """(G, N, N) preferences of groups whose candidates ended once each with `grades` (G, N)."""
    return torch.stack([preference(torch.tensor(row)[:, None]) for row in grades])


def test_preference_by_hand():
    one = preference(torch.tensor([[2], [0], [1]]))  # one draw each: 1 where i ended better, 1/2 on ties
    assert one.tolist() == [[0.5, 1.0, 1.0], [0.0, 0.5, 0.0], [0.0, 1.0, 0.5]]
    # three draws each: i = (2, 0, 1) against j = (2, 2, 2) wins no draw pair and ties 3 of 9
    rated = preference(torch.tensor([[2, 0, 1], [2, 2, 2], [1, 2, 0]]))
    assert rated[0, 1].item() == pytest.approx(3 * 0.5 / 9) and rated[1, 0].item() == pytest.approx(1 - 3 * 0.5 / 9)
    assert rated[0, 2].item() == 0.5  # the same grades in another order: exactly a tie, not 1/2 + rounding
    torch.testing.assert_close(rated + rated.T, torch.ones(3, 3))


def test_loss_and_diagnostics_by_hand():
    grades = _one_draw([[2, 0, 1]])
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
    loss, _ = ranking_loss(q, _one_draw([[0, 2]]), temperature=0.1)
    loss.backward()
    assert q.grad[0, 0, 1] < 0 < q.grad[0, 0, 0]  # descending the loss lifts candidate 1, which ended elegant


def test_groups_whose_candidates_ended_alike_are_refused():
    with pytest.raises(ValueError, match="no pair to rank"):
        ranking_loss(torch.zeros(1, 2, 3), _one_draw([[1, 1, 1], [2, 2, 2]]), temperature=1.0)


def test_a_graded_pair_is_pulled_to_its_chance_not_past_it():
    """Candidate 0 is the better in 7/9 of the draw pairs (ties half): the loss is the cross-entropy with target
    7/9, lowest where sigmoid((Q_0 - Q_1) / T) = 7/9, and its gradient at equal Q is (2 x 7/9 - 1) times that of a
    pair decided for sure."""
    chances = preference(torch.tensor([[2, 2, 0], [0, 0, 1]]))[None]  # (1, 2, 2)
    assert chances[0, 0, 1].item() == pytest.approx(7 / 9)
    target, temperature = 7 / 9, 0.5
    differences = torch.linspace(-2, 2, 401)
    losses = []
    for difference in differences:
        q = torch.tensor([[[float(difference), 0.0]]])
        loss, info = ranking_loss(q, chances, temperature)
        losses.append(loss.item())
        softplus = lambda x: math.log1p(math.exp(x))  # noqa: E731
        assert loss.item() == pytest.approx(target * softplus(-difference / temperature)
                                            + (1 - target) * softplus(difference / temperature), rel=1e-5)
    best = float(differences[int(torch.tensor(losses).argmin())])
    assert best == pytest.approx(temperature * math.log(target / (1 - target)), abs=0.01)
    assert info["ranking_pairs"] == 1
    graded, sure = torch.zeros(1, 1, 2, requires_grad=True), torch.zeros(1, 1, 2, requires_grad=True)
    ranking_loss(graded, chances, temperature)[0].backward()
    ranking_loss(sure, _one_draw([[2, 0]]), temperature)[0].backward()
    assert graded.grad[0, 0, 0].item() == pytest.approx((2 * target - 1) * sure.grad[0, 0, 0].item())


def test_the_reader_keeps_mixed_branches_cut_to_k_and_checks_the_critic(tmp_path):
    path = tmp_path / "branch.json"
    features, candidates = torch.randn(3, 5), torch.randn(3, 2, 4, 7)
    write_branch_result(path, [[(True, True), (False, False)], [(True, False), (True, False)],
                               [(True, False), (True, True)]], features, candidates)
    groups = read_branch_groups([path], FINGERPRINT, feature_dim=5, action_dim=7, chunk_length=3)
    assert groups.num_groups == 2  # the second branch ended alike
    torch.testing.assert_close(groups.features, features[[0, 2]])
    torch.testing.assert_close(groups.candidates, candidates[[0, 2], :, :3])
    torch.testing.assert_close(groups.preference, _one_draw([[2, 0], [1, 2]]))
    assert groups.num_pairs == 2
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


def test_the_reader_grades_branches_continued_several_times(tmp_path):
    """With --repeats, a branch is kept when any candidate is likelier to end better, even where every first
    draw tied; its pairs carry the chances over all draws. A branch whose candidates' draws match is dropped."""
    path = tmp_path / "branch.json"
    elegant, inelegant, failed = (True, True), (True, False), (False, False)
    write_branch_result(path, [[[failed, elegant, elegant], [failed, failed, inelegant]],  # first draws tie
                               [[elegant, failed], [failed, elegant]]],  # the same draws in another order
                        torch.randn(2, 5), torch.randn(2, 2, 4, 7))
    groups = read_branch_groups([path], FINGERPRINT, feature_dim=5, action_dim=7, chunk_length=3)
    assert groups.num_groups == 1 and groups.num_pairs == 1
    # candidate 0 grades (0, 2, 2) against (0, 0, 1): wins 2 x 3 + 0 pairs, ties 2 of 9
    assert groups.preference[0, 0, 1].item() == pytest.approx((6 + 0.5 * 2) / 9)
    report = json.loads(path.read_text())
    assert report["statistics"]["overall"]["elegant_success"]["mixed_branches"] == 2
