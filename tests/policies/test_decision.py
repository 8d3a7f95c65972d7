"""decision.decide_chunk on a sampler and critic written by hand: which rows intervene, and what they execute."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from lerobot_jiti.intervention import DefaultChunk, InterventionController, JitiMode, SelectionRule
from lerobot_jiti.policies.jiti.decision import DecisionNoise, decide_chunk


@dataclass
class Encoding:
    batch_size: int


class ChunksAsNoise:
    """A sampler whose chunks are its noise: the test writes every candidate directly."""

    def decode_default(self, encoding: Encoding, noise: torch.Tensor) -> torch.Tensor:
        return noise.clone()

    def decode(self, encoding: Encoding, noise: torch.Tensor) -> torch.Tensor:
        return noise.clone()


def score(features: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
    """Q = the motion (dim 0) at the chunk's first step: the test knows the best candidate."""
    return candidates[:, :, 0, 0]


def test_the_split_trigger_intervenes_only_where_the_candidates_disagree():
    # (B, N, H, D) = (2, 4, 2, 2); dim 1 a gripper. Row 0: all candidates hold (+1), motions 0, 0.1, 0.2, 0.9.
    # Row 1: candidates 0 and 3 release (-1), motions the same.
    chunks = torch.ones(2, 4, 2, 2)
    chunks[:, :, :, 0] = torch.tensor([0.0, 0.1, 0.2, 0.9])[:, None]
    chunks[1, [0, 3], :, 1] = -1.0
    noise = DecisionNoise(default=chunks[:, 0], candidates=chunks[:, 1:])
    decisions = {}
    for trigger in (False, True):
        controller = InterventionController(JitiMode.JITI, history_window=5, threshold=1e9)
        decisions[trigger] = decide_chunk(ChunksAsNoise(), Encoding(2), torch.zeros(2, 3), noise, controller, score,
                                          SelectionRule.BEST, default_chunk=DefaultChunk.MEDOID,
                                          medoid_discrete_dims=[1], trigger_on_discrete_split=trigger)
    # without it nothing intervenes: row 0's medoid among all four (summed motion distances 1.2, 1.0, 1.0, 2.4: the
    # first of the two central, 1), row 1's among candidate 0's releasers 0 and 3 (equally central: 0)
    assert decisions[False].intervene.tolist() == [False, False]
    assert decisions[False].chosen_index.tolist() == [1, 0]
    # with it the split row intervenes and takes the best-scored (3, motion 0.9); the other keeps its medoid
    assert decisions[True].intervene.tolist() == [False, True]
    assert decisions[True].chosen_index.tolist() == [1, 3]
    torch.testing.assert_close(decisions[True].chunk, chunks[[0, 1], [1, 3]])
