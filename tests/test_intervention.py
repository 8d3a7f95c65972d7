"""The JITI rule and NaN-safe selection on hand-built q sequences."""

from __future__ import annotations

import math

import pytest
import torch

from lerobot_jiti.intervention import (
    InterventionController,
    JitiMode,
    SelectionRule,
    discrete_split,
    select_candidates,
)


def run_sequence(mode: JitiMode, qs: list[float], k: int, tau: float) -> tuple[list[bool], list[float]]:
    controller = InterventionController(mode, history_window=k, threshold=tau)
    flags, dqs = [], []
    for q in qs:
        intervene, dq = controller.decide(torch.tensor([q]) if mode is JitiMode.JITI else None, batch_size=1)
        flags.append(bool(intervene[0]))
        dqs.append(float(dq[0]))
    return flags, dqs


def test_jiti_intervenes_exactly_when_fluctuation_exceeds_tau():
    qs = [1.0, 1.0, 1.05, 2.0, 2.0, 2.0, 0.5]
    flags, dqs = run_sequence(JitiMode.JITI, qs, k=2, tau=0.1)
    # dq against the mean of the previous (up to) 2 values; the first decision has no history.
    expected_dq = [0.0, 0.0, 0.05, abs(2.0 - 1.025), abs(2.0 - 1.525), 0.0, 1.5]
    assert dqs == pytest.approx(expected_dq)
    assert flags == [d > 0.1 for d in expected_dq]
    assert flags == [False, False, False, True, True, False, True]


def test_threshold_is_strict_and_window_is_k():
    flags, dqs = run_sequence(JitiMode.JITI, [0.0, 0.0, 0.0, 0.25], k=3, tau=0.25)
    assert dqs[-1] == 0.25 and flags[-1] is False  # dq == tau does not intervene
    flags, dqs = run_sequence(JitiMode.JITI, [10.0, 0.0, 0.0, 0.0], k=3, tau=0.5)
    assert dqs[-1] == pytest.approx(10.0 / 3)  # window covers 10, 0, 0
    flags, dqs = run_sequence(JitiMode.JITI, [10.0, 0.0, 0.0, 0.0, 0.0], k=3, tau=0.5)
    assert dqs[-1] == pytest.approx(0.0) and flags[-1] is False  # 10 has left the window


def test_full_always_and_off_never():
    flags, _ = run_sequence(JitiMode.FULL, [0.0] * 5, k=2, tau=100.0)
    assert flags == [True] * 5
    flags, _ = run_sequence(JitiMode.OFF, [0.0] * 5, k=2, tau=0.0)
    assert flags == [False] * 5


def test_rows_have_independent_histories_and_reset_clears_them():
    controller = InterventionController(JitiMode.JITI, history_window=1, threshold=0.5)
    controller.decide(torch.tensor([0.0, 5.0]), 2)
    intervene, dq = controller.decide(torch.tensor([1.0, 5.0]), 2)
    assert intervene.tolist() == [True, False]
    assert dq.tolist() == pytest.approx([1.0, 0.0])
    controller.reset()
    intervene, dq = controller.decide(torch.tensor([100.0]), 1)
    assert intervene.tolist() == [False] and dq.tolist() == [0.0]


def test_nonfinite_q_never_triggers_and_keeps_history_clean():
    controller = InterventionController(JitiMode.JITI, history_window=2, threshold=0.1)
    controller.decide(torch.tensor([1.0]), 1)
    intervene, dq = controller.decide(torch.tensor([math.nan]), 1)
    assert not intervene[0] and math.isnan(dq[0])
    intervene, dq = controller.decide(torch.tensor([1.0]), 1)
    assert dq[0] == pytest.approx(0.0)  # the NaN did not enter the mean


SCORES = torch.tensor([[0.3, 0.9, 0.1, 0.5, 0.7], [2.0, -1.0, 0.0, 1.0, 3.0]])


@pytest.mark.parametrize(
    ("rule", "expected"),
    [
        (SelectionRule.BEST, [1, 4]),
        (SelectionRule.WORST, [2, 1]),
        (SelectionRule.MEDIAN, [3, 3]),  # sorted: [.1 .3 .5 .7 .9] -> .5 ; [-1 0 1 2 3] -> 1
    ],
)
def test_selection_rules(rule, expected):
    index, fell_back = select_candidates(SCORES, rule)
    assert index.tolist() == expected
    assert not fell_back.any()


def test_median_of_even_count_is_lower_median():
    index, _ = select_candidates(torch.tensor([[4.0, 1.0, 3.0, 2.0]]), SelectionRule.MEDIAN)
    assert index.tolist() == [3]  # sorted 1,2,3,4 -> lower median 2 at index 3


def test_random_selection_returns_the_callers_draws_and_checks_them():
    indices = torch.tensor([3, 0, 2])
    index, fell_back = select_candidates(torch.zeros(3, 4), SelectionRule.RANDOM, indices)
    assert index.tolist() == [3, 0, 2] and not fell_back.any()
    with pytest.raises(ValueError, match="random_indices"):
        select_candidates(torch.zeros(3, 4), SelectionRule.RANDOM)
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        select_candidates(torch.zeros(3, 4), SelectionRule.RANDOM, torch.tensor([0, 4, 1]))


@pytest.mark.parametrize("rule", [SelectionRule.BEST, SelectionRule.MEDIAN, SelectionRule.WORST])
def test_nan_safe_selection(rule):
    scores = torch.tensor(
        [[math.nan, 0.2, math.inf, -0.5], [math.nan, math.nan, math.nan, math.nan], [0.1, math.nan, -math.inf, 0.4]]
    )
    index, fell_back = select_candidates(scores, rule)
    assert fell_back.tolist() == [False, True, False]
    assert index[1] == 0  # all non-finite: the base policy's own chunk
    for row in (0, 2):
        assert math.isfinite(scores[row, index[row]])
    if rule is SelectionRule.BEST:
        assert index.tolist() == [1, 0, 3]
    if rule is SelectionRule.WORST:
        assert index.tolist() == [3, 0, 0]


def test_record_builds_episode_statistics():
    controller = InterventionController(JitiMode.JITI, history_window=2, threshold=0.1)
    for step, q in enumerate([0.0, 1.0]):
        q_t = torch.tensor([q])
        intervene, dq = controller.decide(q_t, 1)
        chosen = torch.tensor([2 if intervene[0] else 0])
        controller.record(step * 10, q_t, dq, intervene, chosen, q_t + 0.5, decision_ms=12.5 + step)
    stats = controller.episodes[0].to_dict()
    assert stats["decision_ms"] == [12.5, 13.5]
    assert stats["decisions"] == 2 and stats["interventions"] == 1
    assert stats["steps"] == [0, 10] and stats["intervened"] == [False, True]
    assert stats["chosen_index"] == [0, 2] and stats["chosen_q"] == pytest.approx([0.5, 1.5])
    assert stats["intervention_rate"] == pytest.approx(0.5)


def test_invalid_controller_settings():
    with pytest.raises(ValueError, match="history_window"):
        InterventionController(JitiMode.JITI, 0, 0.1)
    with pytest.raises(ValueError, match="threshold"):
        InterventionController(JitiMode.JITI, 2, -1.0)


def test_softmax_selection_draws_from_softmax_of_q_over_beta():
    """Gumbel-max with the caller's uniforms is an exact draw from softmax(Q / beta): frequencies over many rows
    match it, at V-GPS's beta = 1 and at a small beta where it approaches argmax."""
    generator = torch.Generator().manual_seed(0)
    scores = torch.tensor([0.0, 0.5, 1.0, -1.0]).expand(20000, 4)
    for beta in (1.0, 0.2):
        uniforms = torch.rand((20000, 4), generator=generator)
        index, fell_back = select_candidates(scores, SelectionRule.SOFTMAX, uniforms=uniforms, temperature=beta)
        frequencies = torch.bincount(index, minlength=4).float() / 20000
        assert torch.allclose(frequencies, torch.softmax(scores[0] / beta, dim=0), atol=0.015)
        assert not fell_back.any()


def test_softmax_selection_is_nan_safe_and_needs_its_draws():
    scores = torch.tensor([[math.nan, 0.2, math.inf, -0.5], [math.nan] * 4, [1e30, -math.inf, 0.0, 0.0]])
    uniforms = torch.tensor([[0.99, 0.5, 0.99, 0.99], [0.5] * 4, [0.0, 0.999, 0.999, 0.999]])
    index, fell_back = select_candidates(scores, SelectionRule.SOFTMAX, uniforms=uniforms, temperature=1e-12)
    assert fell_back.tolist() == [False, True, False]
    assert index[1] == 0
    for row in (0, 2):
        assert math.isfinite(scores[row, index[row]])
    assert index[2] == 0  # a huge Q with a tiny beta does not overflow into another candidate
    with pytest.raises(ValueError, match="uniforms shaped"):
        select_candidates(scores, SelectionRule.SOFTMAX)
    with pytest.raises(ValueError, match="temperature"):
        select_candidates(scores, SelectionRule.SOFTMAX, uniforms=uniforms, temperature=0.0)


def test_medoid_selection_takes_the_central_chunk_and_ignores_q():
    # Row 0: chunks on a line at 0, 1, 2, 3, 10 -> summed distances 16, 13, 12, 13, 34 (x sqrt(6)): index 2.
    # Row 1: NaN chunks never win and do not count in the others' distances: 5, 6, 7 -> 6 (index 2), not the 5
    # that the two NaN chunks, read as 0, would make central (13 against 14).
    line = torch.tensor([[0.0, 1.0, 2.0, 3.0, 10.0], [math.nan, 5.0, 6.0, 7.0, math.nan]])
    candidates = line[:, :, None, None].expand(2, 5, 3, 2).clone()  # (B, N, H, D)
    scores = torch.tensor([[9.0, -9.0, -9.0, 0.0, 0.0], [0.0, 0.0, -9.0, 0.0, 9.0]])  # Q is not read
    index, fell_back = select_candidates(scores, SelectionRule.MEDOID, candidates=candidates)
    assert index.tolist() == [2, 2] and not fell_back.any()
    index, fell_back = select_candidates(torch.zeros(1, 3), SelectionRule.MEDOID,
                                         candidates=torch.full((1, 3, 2, 2), math.nan))
    assert index.tolist() == [0] and fell_back.tolist() == [True]
    with pytest.raises(ValueError, match="candidate chunks"):
        select_candidates(scores, SelectionRule.MEDOID)


def test_the_medoid_keeps_candidate_0s_choice_on_discrete_dims():
    # dim 1 a gripper (+1 closed, -1 open), dim 0 a motion. Five candidates hold at motions 0, 0.01, 0.02, 0, 0.01;
    # candidate 0 and two others release at 0.3, 0.2 and 0.5. The plain medoid is a holder; keeping candidate
    # 0's release it is the central releaser: summed distances 0.3 (candidate 0), 0.4 (6), 0.5 (7), x sqrt(2).
    candidates = torch.zeros(2, 8, 2, 2)  # (B, N, H, D)
    candidates[:, :, :, 1] = torch.tensor([-1.0, 1, 1, 1, 1, 1, -1, -1])[:, None]
    candidates[:, :, :, 0] = torch.tensor([0.3, 0.0, 0.01, 0.02, 0.0, 0.01, 0.2, 0.5])[:, None]
    candidates[1, 0, :, 1] = 1.0  # batch row 1: candidate 0 holds, so the medoid is one of the holders ...
    candidates[1, 2, 1, 1] = -1.0  # ... but not candidate 2, which releases at its chunk's second step
    scores = torch.zeros(2, 8)
    plain, _ = select_candidates(scores, SelectionRule.MEDOID, candidates=candidates)
    kept, fell_back = select_candidates(scores, SelectionRule.MEDOID, candidates=candidates, discrete_dims=[1])
    assert plain[0] in (1, 2, 3, 4, 5) and kept.tolist() == [0, 5] and not fell_back.any()
    # batch row 1's holders at motions 0.3 (0), 0, 0.02, 0, 0.01 (1, 3, 4, 5): 5 is central, 2 does not count
    assert select_candidates(scores, SelectionRule.MEDOID, candidates=candidates, discrete_dims=[-1])[0].tolist() == [0, 5]
    candidates[0, 0] = math.nan  # no choice of candidate 0's to keep: the plain medoid among the finite others
    kept, _ = select_candidates(scores, SelectionRule.MEDOID, candidates=candidates, discrete_dims=[1])
    assert kept[0] == select_candidates(scores, SelectionRule.MEDOID, candidates=candidates)[0][0] != 0
    with pytest.raises(ValueError, match="must index the chunks' 2 action dimensions"):
        select_candidates(scores, SelectionRule.MEDOID, candidates=candidates, discrete_dims=[2])


def test_discrete_split_is_where_finite_candidates_disagree_on_a_discrete_dim():
    candidates = torch.full((4, 3, 2, 2), -1.0)  # (B, N, H, D): every step of every candidate below 0
    candidates[1, 2, 1, 1] = 1.0  # row 1: one candidate above 0 at its second step of dim 1
    candidates[2, 2, 0, 0] = 1.0  # row 2: above 0 on dim 0 only
    candidates[3, 2, 0, 1] = 1.0  # row 3: the only candidate above 0 is not finite, so nothing splits
    candidates[3, 2, 1, 0] = math.nan
    assert discrete_split(candidates, [1]).tolist() == [False, True, False, False]
    assert discrete_split(candidates, [0, -1]).tolist() == [False, True, True, False]
    assert discrete_split(candidates, []).tolist() == [False] * 4
    with pytest.raises(ValueError, match="must index the chunks' 2 action dimensions"):
        discrete_split(candidates, [-3])


def test_which_rules_read_the_critic():
    assert {rule for rule in SelectionRule if not rule.reads_scores} == {SelectionRule.RANDOM, SelectionRule.MEDOID}
