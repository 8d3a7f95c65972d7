"""Just-in-Time Intervention: when to intervene, and which candidate chunk to execute.

The controller knows nothing about LeRobot batches: critic values go in, decisions come out.

At every new-chunk decision the wrapper scores the base policy's default chunk A0 with the critic,
q_t = Q(s_t, A0), and asks :meth:`InterventionController.decide` whether to intervene:

    dq_t = |q_t - mean(q_{t-k}, ..., q_{t-1})|        (the last k decisions of this episode)
    intervene  <=>  dq_t > tau                          (mode "jiti")

With an empty history (first decision of an episode) there is nothing to fluctuate against: dq = 0.
The history holds q of the *default* chunk, the signal being monitored, whatever was executed: the base
policy's own chunk, or with `DefaultChunk.MEDOID` the medoid of the N candidates.
Mode "full" intervenes at every decision (Full-Guidance), mode "off" never does.

When intervening, :func:`select_candidates` picks among the N scored candidates by the selection rule
(best / median / worst Q; a draw from softmax(Q / beta), V-GPS's rule; or, ignoring Q, uniformly at random
or the medoid chunk, OpenTau's best-of-N heuristic, as baselines), NaN-safe: non-finite scores (for the
medoid: non-finite chunks) never win, and a row where none can win falls back to candidate 0 (the base
policy's own chunk).

The medoid is a consensus: where most candidates keep a discrete command (a gripper closed) and a few change it,
it never executes the change, and a base that releases in a minority of its samples per decision then never
releases. With `discrete_dims` it is taken among the candidates that make candidate 0's choice on those dims
(the side of their normalization centre, 0, on every executed row), so the base's own sampled timing of a grasp
or release is kept and only the continuous motion is a consensus. And :func:`discrete_split` tells where the
candidates disagree on such a choice, where a JITI run may also intervene (`trigger_on_discrete_split`) so that the
critic, not the consensus or the base's draw, decides whether to grasp or release.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import torch
from torch import Tensor


class JitiMode(StrEnum):
    """When candidates are sampled and the critic chooses."""

    OFF = "off"  # never: the base policy runs unchanged
    FULL = "full"  # every decision (Full-Guidance, best-of-N on every re-plan)
    JITI = "jiti"  # only when the critic's value of the default chunk fluctuates


class SelectionRule(StrEnum):
    """Which of the N scored candidates to execute when intervening."""

    BEST = "best"  # argmax Q (the method)
    MEDIAN = "median"  # the candidate with the median Q (case study)
    WORST = "worst"  # argmin Q (case study: shows the critic's ranking matters)
    RANDOM = "random"  # uniform among the N candidates, ignoring Q (baseline)
    SOFTMAX = "softmax"  # drawn with probability softmax(Q / beta) (V-GPS's rule; beta = selection_temperature)
    MEDOID = "medoid"  # the chunk closest to all the others, ignoring Q (OpenTau's best-of-N heuristic)

    @property
    def reads_scores(self) -> bool:
        """Whether the rule uses the critic's values (random and medoid choose without them)."""
        return self not in (SelectionRule.RANDOM, SelectionRule.MEDOID)


class DefaultChunk(StrEnum):
    """Which chunk a decision executes when it does not intervene."""

    BASE = "base"  # the base policy's own sample, candidate 0 (the paper's JITI)
    MEDOID = "medoid"  # the medoid of the N candidates, decoded at every decision


def select_candidates(
    scores: Tensor,
    rule: SelectionRule,
    random_indices: Tensor | None = None,
    *,
    uniforms: Tensor | None = None,
    temperature: float = 1.0,
    candidates: Tensor | None = None,
    discrete_dims: Sequence[int] = (),
) -> tuple[Tensor, Tensor]:
    """Pick one candidate per row.

    Args:
        scores: (B, N) critic values of the N candidates of each row.
        rule: the selection rule.
        random_indices: (B,) the uniform draws ``SelectionRule.RANDOM`` returns (the caller draws them from
            its per-episode streams, so they do not depend on the other rows); required for that rule.
        uniforms: (B, N) draws in [0, 1), one per candidate, from the same streams; required for
            ``SelectionRule.SOFTMAX``, which turns them into Gumbel noise: argmax(Q + beta * Gumbel) is an exact
            draw from softmax(Q / beta), and never overflows however small beta is.
        temperature: beta of ``SelectionRule.SOFTMAX`` (> 0, in the critic's value units): the Q difference that
            makes one candidate e times likelier than another.
        candidates: (B, N, H, D) the candidate chunks; required for ``SelectionRule.MEDOID``, which takes the
            chunk with the least summed Euclidean distance to the row's other finite chunks.
        discrete_dims: action dimensions (indices into D) the medoid treats as a discrete choice: it is taken among
            the finite candidates on the same side of 0 as candidate 0 on every executed row of these dims (all
            finite candidates where candidate 0 is not finite). Only ``SelectionRule.MEDOID`` reads it.

    Returns:
        indices: (B,) long, index of the chosen candidate in [0, N).
        fell_back: (B,) bool, True where the rule had nothing to choose from (every score non-finite; for the
            medoid every chunk non-finite) and candidate 0 was taken.
    """
    if scores.ndim != 2:
        raise ValueError(f"scores must be (B, N), got shape {tuple(scores.shape)}")
    batch_size, num_candidates = scores.shape
    if rule is SelectionRule.RANDOM:
        if random_indices is None or random_indices.shape != (batch_size,):
            raise ValueError(f"the random rule needs random_indices shaped ({batch_size},), one per row")
        if bool(((random_indices < 0) | (random_indices >= num_candidates)).any()):
            raise ValueError(f"random_indices must lie in [0, {num_candidates})")
        return random_indices.to(scores.device), torch.zeros(batch_size, dtype=torch.bool, device=scores.device)
    if rule is SelectionRule.MEDOID:
        return _medoid(scores, candidates, discrete_dims)

    finite = torch.isfinite(scores)
    fell_back = ~finite.any(dim=1)
    if rule is SelectionRule.BEST:
        masked = torch.where(finite, scores, torch.full_like(scores, -torch.inf))
        indices = masked.argmax(dim=1)
    elif rule is SelectionRule.WORST:
        masked = torch.where(finite, scores, torch.full_like(scores, torch.inf))
        indices = masked.argmin(dim=1)
    elif rule is SelectionRule.MEDIAN:
        # Sort with non-finite scores pushed to the end, then take the lower median of the finite ones.
        masked = torch.where(finite, scores, torch.full_like(scores, torch.inf))
        order = masked.argsort(dim=1)
        num_finite = finite.sum(dim=1)
        median_rank = ((num_finite - 1).clamp(min=0) // 2).unsqueeze(1)
        indices = order.gather(1, median_rank).squeeze(1)
    elif rule is SelectionRule.SOFTMAX:
        if uniforms is None or uniforms.shape != (batch_size, num_candidates):
            raise ValueError(
                f"the softmax rule needs uniforms shaped ({batch_size}, {num_candidates}), one per candidate"
            )
        if not (math.isfinite(temperature) and temperature > 0):
            raise ValueError(f"the softmax rule's temperature (beta) must be a finite number > 0, got {temperature}")
        gumbel = -torch.log(-torch.log(uniforms.to(scores.device).clamp(min=torch.finfo(scores.dtype).tiny)))
        masked = torch.where(finite, scores + temperature * gumbel, torch.full_like(scores, -torch.inf))
        indices = masked.argmax(dim=1)
    else:  # pragma: no cover - StrEnum exhausts the cases
        raise ValueError(f"unknown selection rule {rule!r}")
    indices = torch.where(fell_back, torch.zeros_like(indices), indices)
    return indices, fell_back


def _medoid(scores: Tensor, candidates: Tensor | None, discrete_dims: Sequence[int] = ()) -> tuple[Tensor, Tensor]:
    """(B,) index of each row's medoid chunk among its finite candidates (those making candidate 0's choice on
    `discrete_dims`), and (B,) where none is finite."""
    batch_size, num_candidates = scores.shape
    if candidates is None or candidates.ndim != 4 or candidates.shape[:2] != (batch_size, num_candidates):
        raise ValueError(
            f"the medoid rule needs the candidate chunks shaped ({batch_size}, {num_candidates}, H, D), got "
            f"{None if candidates is None else tuple(candidates.shape)}"
        )
    flat = candidates.flatten(start_dim=2).to(torch.float64)  # (B, N, H * D)
    eligible = torch.isfinite(flat).all(dim=2)  # (B, N): finite chunks ...
    if discrete_dims:  # ... making candidate 0's choice, where candidate 0 is finite and so has one to keep
        sides = _discrete_sides(candidates, discrete_dims)
        same_choice = (sides == sides[:, :1]).flatten(start_dim=2).all(dim=2)  # (B, N)
        eligible = eligible & (same_choice | ~eligible[:, :1])
    flat = torch.where(eligible.unsqueeze(2), flat, torch.zeros_like(flat))
    distances = torch.cdist(flat, flat, compute_mode="donot_use_mm_for_euclid_dist")  # (B, N, N), exact differences
    distances = torch.where(eligible.unsqueeze(1), distances, torch.zeros_like(distances))  # only eligible others count
    total = torch.where(eligible, distances.sum(dim=2), torch.full_like(distances[..., 0], torch.inf))
    fell_back = ~eligible.any(dim=1)
    indices = torch.where(fell_back, torch.zeros(batch_size, dtype=torch.long, device=scores.device),
                          total.argmin(dim=1).to(scores.device))
    return indices, fell_back.to(scores.device)


def discrete_split(candidates: Tensor, discrete_dims: Sequence[int]) -> Tensor:
    """(B,) bool: rows whose finite candidates (B, N, H, D) disagree on which side of 0 some executed step of
    `discrete_dims` lies (a grasp or release only some of them make); False without `discrete_dims`."""
    if not discrete_dims:
        return torch.zeros(candidates.shape[0], dtype=torch.bool, device=candidates.device)
    sides = _discrete_sides(candidates, discrete_dims).flatten(start_dim=2)  # (B, N, H * len(discrete_dims))
    finite = torch.isfinite(candidates).flatten(start_dim=2).all(dim=2).unsqueeze(2)  # (B, N, 1)
    above = (sides & finite).any(dim=1)  # (B, steps): some finite candidate above 0 there
    below = (~sides & finite).any(dim=1)
    return (above & below).any(dim=1)


def _discrete_sides(candidates: Tensor, discrete_dims: Sequence[int]) -> Tensor:
    """(B, N, H, len(discrete_dims)) bool: each candidate's executed steps above 0 on `discrete_dims`."""
    action_dim = candidates.shape[3]
    if any(not -action_dim <= dim < action_dim for dim in discrete_dims):
        raise ValueError(f"discrete_dims {list(discrete_dims)} must index the chunks' {action_dim} action dimensions")
    return candidates[..., list(discrete_dims)] > 0


@dataclass
class EpisodeStatistics:
    """What happened at the decisions of one episode (one batch row), for reports and plots."""

    decisions: int = 0
    interventions: int = 0
    steps: list[int] = field(default_factory=list)  # env step index of each decision
    q: list[float] = field(default_factory=list)  # Q of the default chunk (nan when not scored)
    dq: list[float] = field(default_factory=list)  # fluctuation |q - mean(history)| (nan when not scored)
    intervened: list[bool] = field(default_factory=list)
    chosen_index: list[int] = field(default_factory=list)  # 0 = the base policy's own chunk
    chosen_q: list[float] = field(default_factory=list)  # Q of the executed chunk (nan when not scored)
    critic_failures: int = 0  # decisions where the critic returned non-finite values
    decision_ms: list[float] = field(default_factory=list)  # wall time of each decision (the whole batch)

    def to_dict(self) -> dict:
        return {
            "decisions": self.decisions,
            "interventions": self.interventions,
            "intervention_rate": self.interventions / self.decisions if self.decisions else 0.0,
            "critic_failures": self.critic_failures,
            "steps": self.steps,
            "q": self.q,
            "dq": self.dq,
            "intervened": self.intervened,
            "chosen_index": self.chosen_index,
            "chosen_q": self.chosen_q,
            "decision_ms": self.decision_ms,
        }


def check_trigger_settings(history_window: int, threshold: float) -> None:
    """The trigger's settings rule, stated once: the controller and `JitiConfig.validate_settings` both apply it
    (the config names the flag, `--policy.<message>`)."""
    if history_window < 1:
        raise ValueError(f"history_window (k) must be >= 1, got {history_window}")
    if not threshold >= 0:  # NaN fails too
        raise ValueError(f"threshold (tau) must be >= 0, got {threshold}")


class InterventionController:
    """Per-row q history, the fluctuation trigger, and per-episode statistics.

    Args:
        mode: off / full / jiti.
        history_window: k, how many past decisions the moving mean covers (>= 1).
        threshold: tau, intervene when dq > tau (>= 0).
    """

    def __init__(self, mode: JitiMode, history_window: int, threshold: float):
        check_trigger_settings(history_window, threshold)
        self.mode = JitiMode(mode)
        self.history_window = history_window
        self.threshold = threshold
        self.reset()

    def reset(self) -> None:
        """Forget the q history and start new per-episode statistics."""
        self._history: list[list[float]] = []
        self.episodes: list[EpisodeStatistics] = []

    def _ensure_rows(self, batch_size: int) -> None:
        if not self.episodes:
            self._history = [[] for _ in range(batch_size)]
            self.episodes = [EpisodeStatistics() for _ in range(batch_size)]
        elif len(self.episodes) != batch_size:
            raise ValueError(
                f"batch size changed within an episode ({len(self.episodes)} -> {batch_size}); "
                "call reset() when starting new episodes"
            )

    @property
    def needs_critic(self) -> bool:
        """Whether the default chunk must be scored at each decision (jiti mode only)."""
        return self.mode is JitiMode.JITI

    def decide(self, q_default: Tensor | None, batch_size: int) -> tuple[Tensor, Tensor]:
        """Decide, per row, whether to intervene at this decision, and update the q history.

        Args:
            q_default: (B,) critic value of the default chunk, or None when not scored (modes off/full).
            batch_size: B.

        Returns:
            intervene: (B,) bool.
            dq: (B,) float fluctuation (nan where not scored or the critic failed).
        """
        self._ensure_rows(batch_size)
        if self.mode is JitiMode.OFF:
            return torch.zeros(batch_size, dtype=torch.bool), torch.full((batch_size,), torch.nan)
        if self.mode is JitiMode.FULL:
            return torch.ones(batch_size, dtype=torch.bool), torch.full((batch_size,), torch.nan)
        if q_default is None or q_default.shape != (batch_size,):
            raise ValueError(f"jiti mode needs q_default of shape ({batch_size},), got {q_default!r}")
        q_values = q_default.detach().float().cpu().tolist()
        intervene = torch.zeros(batch_size, dtype=torch.bool)
        dq = torch.full((batch_size,), torch.nan)
        for row, q in enumerate(q_values):
            if not torch.isfinite(torch.tensor(q)):
                continue  # critic failure: execute the default chunk, keep the history clean
            history = self._history[row]
            fluctuation = abs(q - sum(history) / len(history)) if history else 0.0
            dq[row] = fluctuation
            intervene[row] = fluctuation > self.threshold
            history.append(q)
            del history[: -self.history_window]
        return intervene, dq

    def record(
        self,
        step: int,
        q_default: Tensor | None,
        dq: Tensor,
        intervene: Tensor,
        chosen_index: Tensor,
        chosen_q: Tensor | None,
        decision_ms: float = float("nan"),
    ) -> None:
        """Append one decision of every row to its episode statistics (all tensors shaped (B,)).

        `decision_ms` is the wall time of the (batched) decision, recorded for every row.
        """
        batch_size = intervene.shape[0]
        self._ensure_rows(batch_size)
        nan = torch.full((batch_size,), torch.nan)
        q_list = (nan if q_default is None else q_default.detach().float().cpu()).tolist()
        chosen_q_list = (nan if chosen_q is None else chosen_q.detach().float().cpu()).tolist()
        for row, stats in enumerate(self.episodes):
            stats.decisions += 1
            stats.interventions += int(intervene[row])
            stats.steps.append(step)
            stats.q.append(q_list[row])
            stats.dq.append(float(dq[row]))
            stats.intervened.append(bool(intervene[row]))
            stats.chosen_index.append(int(chosen_index[row]))
            stats.chosen_q.append(chosen_q_list[row])
            stats.decision_ms.append(decision_ms)
            if q_default is not None and not torch.isfinite(torch.tensor(q_list[row])):
                stats.critic_failures += 1
