"""Just-in-Time Intervention: when to intervene, and which candidate chunk to execute.

The controller knows nothing about LeRobot batches: critic values go in, decisions come out.

At every new-chunk decision the wrapper scores the base policy's default chunk A0 with the critic,
q_t = Q(s_t, A0), and asks :meth:`InterventionController.decide` whether to intervene:

    dq_t = |q_t - mean(q_{t-k}, ..., q_{t-1})|        (the last k decisions of this episode)
    intervene  <=>  dq_t > tau                          (mode "jiti")

With an empty history (first decision of an episode) there is nothing to fluctuate against: dq = 0.
The history holds q of the *default* chunk, the signal being monitored, whatever was executed.
Mode "full" intervenes at every decision (Full-Guidance), mode "off" never does.

When intervening, :func:`select_candidates` picks among the N scored candidates by the selection rule
(best / median / worst Q, or uniformly at random as a baseline), NaN-safe: non-finite scores never win,
and a row whose scores are all non-finite falls back to candidate 0 (the base policy's own chunk).
"""

from __future__ import annotations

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


def select_candidates(
    scores: Tensor, rule: SelectionRule, random_indices: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Pick one candidate per row.

    Args:
        scores: (B, N) critic values of the N candidates of each row.
        rule: the selection rule.
        random_indices: (B,) the uniform draws ``SelectionRule.RANDOM`` returns (the caller draws them from
            its per-episode streams, so they do not depend on the other rows); required for that rule.

    Returns:
        indices: (B,) long, index of the chosen candidate in [0, N).
        fell_back: (B,) bool, True where every score of the row was non-finite and candidate 0 was taken.
    """
    if scores.ndim != 2:
        raise ValueError(f"scores must be (B, N), got shape {tuple(scores.shape)}")
    batch_size, num_candidates = scores.shape
    finite = torch.isfinite(scores)
    fell_back = ~finite.any(dim=1)
    if rule is SelectionRule.RANDOM:
        if random_indices is None or random_indices.shape != (batch_size,):
            raise ValueError(f"the random rule needs random_indices shaped ({batch_size},), one per row")
        if bool(((random_indices < 0) | (random_indices >= num_candidates)).any()):
            raise ValueError(f"random_indices must lie in [0, {num_candidates})")
        return random_indices.to(scores.device), torch.zeros_like(fell_back)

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
    else:  # pragma: no cover - StrEnum exhausts the cases
        raise ValueError(f"unknown selection rule {rule!r}")
    indices = torch.where(fell_back, torch.zeros_like(indices), indices)
    return indices, fell_back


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
