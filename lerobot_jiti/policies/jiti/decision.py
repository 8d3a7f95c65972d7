"""One new-chunk decision as a pure function: candidates in, a `Decision` record out.

    default   = sampler.decode_default(encoding, noise.default)        # the base's own chunk, (B, 1, H, D)
    q_default = score(features, default)                               # jiti mode only
    intervene, dq = controller.decide(q_default)                       # the trigger
    if any(intervene):
        candidates = [default, sampler.decode(encoding, noise.candidates)]   # (B, N, H, D)
        chosen     = select(score(features, candidates), selection)          # rows that intervene (medoid: by
                                                                             # the candidates themselves)
    else: chosen = 0                                                         # nothing else decoded

With `default_chunk="medoid"` the N candidates are decoded and scored first, at every decision; the medoid among
them takes candidate 0's place as the chunk the trigger watches and a row that does not intervene executes. With
`trigger_on_discrete_split` a row whose candidates disagree on a `medoid_discrete_dims` choice (some grasp or
release, others not) intervenes too, whatever its fluctuation.

The policy (`modeling_jiti.py`) draws the noise, records the `Decision` once in its episode statistics and keeps
the latest one for inspection (`JitiPolicy.last_decision`); nothing here touches LeRobot batches or streams.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lerobot_jiti.intervention import (
    DefaultChunk,
    InterventionController,
    SelectionRule,
    discrete_split,
    select_candidates,
)
from lerobot_jiti.sampling import CandidateSampler

#: `score(features (B, F), candidates (B, N, H, D)) -> (B, N)` critic values, or None when the critic failed
Scorer = Callable[[Tensor, Tensor], Tensor | None]


@dataclass(frozen=True)
class DecisionNoise:
    """The noise of one decision, drawn by the caller from its per-episode streams.

    Attributes:
        default: (B, H_model, D_model) the default chunk's noise (candidate 0, the base's own chunk).
        candidates: (B, N - 1, H_model, D_model) the other candidates' noise, drawn at every decision so each
            row's stream advances alike whether it intervenes or not.
        random_indices: (B,) the uniform draws of `selection=random`; None for the other rules.
        uniforms: (B, N) the draws in [0, 1) of `selection=softmax`, one per candidate; None for the other rules.
    """

    default: Tensor
    candidates: Tensor
    random_indices: Tensor | None = None
    uniforms: Tensor | None = None


@dataclass(frozen=True)
class Decision:
    """What one new-chunk decision did for every batch row.

    Attributes:
        candidates: (B, N, H, D) the decoded candidates; N = 1 (the default alone) when no row intervened.
        scores: (B, N) critic values of `candidates`; None when nothing was scored (mode off); non-finite
            where the critic failed.
        intervene: (B,) bool, the rows that chose among the candidates.
        chosen_index: (B,) long index into `candidates` of the executed chunk, 0 = the base's own.
        default_index: (B,) long index into `candidates` of the chunk executed without an intervention and scored
            as q_default: 0 (the base's own), or the medoid with `default_chunk="medoid"`.
        q_default: (B,) critic value of the default chunk (None when it was not scored).
        dq: (B,) the trigger's fluctuation |q - mean(last k)| (NaN outside jiti mode or on a critic failure).
        fell_back: (B,) bool, rows that intervened but had only non-finite scores, so took the default.
        features: (B, F) the critic's state input the scores were computed from (None in mode off): with
            `candidates` and `scores`, everything needed to score this decision again (the branching data).
    """

    candidates: Tensor
    scores: Tensor | None
    intervene: Tensor
    chosen_index: Tensor
    q_default: Tensor | None
    dq: Tensor
    fell_back: Tensor
    features: Tensor | None
    default_index: Tensor

    @property
    def chunk(self) -> Tensor:
        """(B, H, D) the chunk each row executes."""
        rows = torch.arange(self.candidates.shape[0], device=self.candidates.device)
        return self.candidates[rows, self.chosen_index.to(self.candidates.device)]

    @property
    def chosen_q(self) -> Tensor | None:
        """(B,) critic value of the executed chunk (None when nothing was scored)."""
        if self.scores is None:
            return self.q_default
        return self.scores.gather(1, self.chosen_index.to(self.scores.device).unsqueeze(1)).squeeze(1)


def decide_chunk(
    sampler: CandidateSampler,
    encoding: Any,
    features: Tensor | None,
    noise: DecisionNoise,
    controller: InterventionController,
    score: Scorer,
    selection: SelectionRule,
    temperature: float = 1.0,
    default_chunk: DefaultChunk = DefaultChunk.BASE,
    medoid_discrete_dims: Sequence[int] = (),
    trigger_on_discrete_split: bool = False,
) -> Decision:
    """Make one decision for every row of `encoding` (see the module docstring).

    Args:
        sampler: decodes candidate chunks from the base's encoding of the observation.
        encoding: `sampler.encode(batch)` of this decision's observation.
        features: (B, F) the critic's state features; None in mode off (never scored).
        noise: this decision's noise.
        controller: the trigger (its q history advances here).
        score: the critic's scorer.
        selection: which scored candidate an intervening row executes.
        temperature: beta of `selection=softmax` (unused by the other rules).
        default_chunk: what a row executes, and the trigger scores, when it does not intervene.
        medoid_discrete_dims: action dimensions the medoid (as the default chunk or the selection) keeps at the
            base's own choice (`intervention.select_candidates`).
        trigger_on_discrete_split: also intervene in rows whose candidates disagree on `medoid_discrete_dims`
            (`intervention.discrete_split`); only with `default_chunk` medoid, the one default that decodes the N
            candidates before the trigger (ignored with the base's own chunk).
    """
    batch_size = encoding.batch_size
    default = sampler.decode_default(encoding, noise.default).unsqueeze(1)  # (B, 1, H, D)
    candidates = scores = q_default = None
    default_index = torch.zeros(batch_size, dtype=torch.long)  # candidate 0, the base's own
    if default_chunk is DefaultChunk.MEDOID:  # every candidate first: the default is chosen among them
        candidates, scores = _scored_candidates(sampler, encoding, features, noise, default, score)
        default_index, _ = select_candidates(scores, SelectionRule.MEDOID, candidates=candidates,
                                             discrete_dims=medoid_discrete_dims)
        default_index = default_index.cpu()
        q_default = scores.gather(1, default_index.to(scores.device).unsqueeze(1)).squeeze(1).cpu()
    elif controller.needs_critic:
        default_scores = score(features, default)
        q_default = torch.full((batch_size,), torch.nan) if default_scores is None else default_scores[:, 0]
    intervene, dq = controller.decide(q_default, batch_size)
    if trigger_on_discrete_split and candidates is not None:
        intervene = intervene | discrete_split(candidates, medoid_discrete_dims).cpu()
    if candidates is None and not bool(intervene.any()):
        return Decision(default, None if q_default is None else q_default.unsqueeze(1), intervene, default_index,
                        q_default, dq, torch.zeros(batch_size, dtype=torch.bool), features, default_index)
    if candidates is None:
        candidates, scores = _scored_candidates(sampler, encoding, features, noise, default, score)
    index, fell_back = select_candidates(scores, selection, noise.random_indices, uniforms=noise.uniforms,
                                         temperature=temperature, candidates=candidates,
                                         discrete_dims=medoid_discrete_dims)
    intervening = intervene.cpu()
    index = torch.where(intervening, index.cpu(), default_index)
    if q_default is None:
        q_default = scores[:, 0]
    return Decision(candidates, scores, intervene, index, q_default, dq, fell_back.cpu() & intervening, features,
                    default_index)


def _scored_candidates(sampler: CandidateSampler, encoding: Any, features: Tensor | None, noise: DecisionNoise,
                       default: Tensor, score: Scorer) -> tuple[Tensor, Tensor]:
    """(B, N, H, D) the default (B, 1, H, D) and the N - 1 other candidates, and their (B, N) scores (NaN where the
    critic failed)."""
    candidates = torch.cat([default, sampler.decode(encoding, noise.candidates)], dim=1)
    scores = score(features, candidates)
    if scores is None:
        scores = torch.full(candidates.shape[:2], torch.nan, device=candidates.device)
    return candidates, scores
