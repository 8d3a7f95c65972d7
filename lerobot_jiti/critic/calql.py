"""Calibrated Q-Learning (Cal-QL) for the chunk-level Elegance Critic, in one readable file.

Cal-QL: Nakamoto et al., "Cal-QL: Calibrated Offline RL Pre-Training for Efficient Online Fine-Tuning",
NeurIPS 2023, https://arxiv.org/abs/2303.05479 (reference code: github.com/nakamotoo/Cal-QL, and CORL's
single-file `algorithms/finetune/cal_ql.py`, whose structure and diagnostics this file follows).
Used here as in the JITI paper: transitions are K-step action chunks on frozen base-policy features.

For a batch of chunk transitions (s, A, R, s', V_mu(s)) and an ensemble of E Q heads:

    TD:   y = R + has_next * gamma^K * max_{A'_m ~ pi(s')} min_e Q'_e(s', A'_m)       (max-target backup)
          L_td = sum_e mean_b (Q_e(s, A) - y)^2
    OOD:  A_rand ~ U(action box), A_cur ~ pi(s), A_next ~ pi(s'), all scored at s;
          calibration: Q_e(s, A_cur|next) <- max(Q_e(s, A_cur|next), V_mu(s))          (Cal-QL; bound_rate)
          lse_e = temp * logsumexp([Q_rand - log U, Q_next - log pi, Q_cur - log pi] / temp)  (importance-sampled)
               or temp * logsumexp([Q_rand, Q_e(s, A), Q_next, Q_cur] / temp)                (no densities)
          diff_e = mean_b (lse_e - Q_e(s, A))                                              ("CQL diff")
          gap_e  = diff_e - c,  c = temp * log n + log|box| (importance-sampled) or temp * log n (plain)  ("CQL gap")
          L_cql = alpha * sum_e diff_e                      (fixed alpha, the paper's 5.0), or Lagrange:
          L_cql = alpha' * alpha * sum_e (gap_e - target),  L_alpha' = -alpha' * alpha * mean_e (gap_e - target)

The constant c is what the logsumexp adds for a critic that values every chunk alike: the log of the n samples
it sums over and, with densities, the log-volume of the action box (-log U; K x D x log 2 = 48.5 for a [-1, 1]
box at K = 10, D = 7). It does not change any gradient, so the fixed-alpha loss is CQL's; but the Lagrange form
compares the difference with a target, and with c inside it the multiplier would grow from the first step (a
difference of ~ +50 against a target of 0.5) whatever the critic does. gap_e is the soft maximum of Q over the
OOD chunks minus Q of the data chunk, in Q's own units, 0 for a critic that cannot tell them apart; the target
(`cql_target_action_gap`, the paper's 0.5) bounds how much more the critic may value OOD chunks than data.
    Actor (only supplies OOD samples, never acts): L_pi = mean(temperature * log pi(A~|s) - min_e Q_e(s, A~)),
          L_temperature = -mean(log temperature * (log pi + target_entropy)).

"pi" is either the auxiliary tanh-Gaussian chunk actor (`policy_samples="actor"`, densities known, so the
importance-sampled form) or candidates of the frozen base policy (`policy_samples="base"`, no densities, so
the plain form with the data chunk inside the logsumexp).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lerobot_jiti.critic.actor import ActionBox, TanhGaussianChunkActor
from lerobot_jiti.critic.networks import EleganceCritic

POLICY_SAMPLE_SOURCES = ("actor", "base")


def check_policy_samples(source: str) -> None:
    """The rule for `policy_samples`, stated once (CalQL and `JitiConfig.validate_settings` apply it)."""
    if source not in POLICY_SAMPLE_SOURCES:
        raise ValueError(f"policy_samples={source!r} is not one of {list(POLICY_SAMPLE_SOURCES)}")


@dataclass
class CalQLSettings:
    """Hyper-parameters of the loss. Each field is the `JitiConfig` field of the same name, documented there (and in
    `lerobot-train --policy.type=jiti --help`); `JitiConfig.calql_settings()` copies them by name, and
    tests/critic/test_calql.py checks that names and defaults agree."""

    discount: float = 0.98
    critic_chunk_length: int = 10
    cql_alpha: float = 5.0
    cql_lagrange: bool = False
    cql_target_action_gap: float = 0.5
    cql_num_samples: int = 4
    cql_temperature: float = 1.0
    calql_calibration: bool = True
    max_target_backup: bool = True
    policy_samples: str = "actor"
    actor_target_entropy: float | None = None

    @property
    def chunk_discount(self) -> float:
        """gamma^K, the discount across one chunk transition."""
        return self.discount**self.critic_chunk_length


@dataclass
class ChunkTransitions:
    """A batch of K-step chunk transitions, as tensors.

    Attributes:
        features: (B, F) frozen base features of s_t.
        next_features: (B, F) frozen base features of s_{t+K} (arbitrary where `has_next` is False).
        actions: (B, K, D) the dataset chunk A_t, normalized.
        chunk_reward: (B,) R_t = sum_i gamma^i r_{t+i}.
        has_next: (B,) False where s_{t+K} lies past the episode end (no bootstrap).
        mc_return: (B,) Monte-Carlo return V_mu(s_t) of the behaviour data.
        base_candidates: (B, M, K, D) base-policy chunks at s_t (for `policy_samples="base"`).
        next_base_candidates: (B, M, K, D) base-policy chunks at s_{t+K}.
    """

    features: Tensor
    next_features: Tensor
    actions: Tensor
    chunk_reward: Tensor
    has_next: Tensor
    mc_return: Tensor
    base_candidates: Tensor | None = None
    next_base_candidates: Tensor | None = None


# --- the loss terms, as pure functions (tested against hand-computed values) ---------------------------
def td_target(
    chunk_reward: Tensor, next_q: Tensor, has_next: Tensor, chunk_discount: float, max_backup: bool = True
) -> Tensor:
    """y = R + has_next * gamma^K * V(s'), V(s') = max over the M sampled next chunks (or the first one).

    Args:
        chunk_reward: (B,).
        next_q: (B, M) target-network values (ensemble minimum) of M next chunks at s'.
        has_next: (B,) bool.
        chunk_discount: gamma^K.
        max_backup: max over the M samples (Cal-QL's max-target backup) instead of the first sample.
    """
    next_value = next_q.max(dim=1).values if max_backup else next_q[:, 0]
    return chunk_reward + has_next.float() * chunk_discount * next_value


def calibrate(q_policy: Tensor, mc_return: Tensor) -> tuple[Tensor, Tensor]:
    """Cal-QL's bound max(Q, V_mu) on policy samples.

    Args:
        q_policy: (E, B, M) Q of policy samples at s.
        mc_return: (B,) V_mu(s).

    Returns:
        the lifted values (E, B, M) and the fraction of entries the bound lifted (bound_rate).
    """
    bound = mc_return.view(1, -1, 1).expand_as(q_policy)
    return torch.maximum(q_policy, bound), (q_policy < bound).float().mean()


def cql_difference(q_data: Tensor, ood_groups: list[Tensor], temperature: float = 1.0) -> Tensor:
    """Per-head CQL difference mean_b(temp * logsumexp(OOD / temp) - Q(s, A_data)).

    Args:
        q_data: (E, B) Q of the dataset chunks.
        ood_groups: tensors (E, B, M_i), already importance-weighted (or including q_data) by the caller.
        temperature: the CQL temperature.

    Returns:
        (E,) differences.
    """
    ood = torch.cat(ood_groups, dim=-1)
    lse = torch.logsumexp(ood / temperature, dim=-1) * temperature
    return (lse - q_data).mean(dim=1)


def logsumexp_constant(num_samples: int, temperature: float, log_box_volume: float | Tensor | None) -> float:
    """c, what the CQL logsumexp over `num_samples` chunks adds for a critic that values every chunk alike:
    temp * log n, plus the box's log-volume (-log U) when the samples are importance-weighted (None: plain form)."""
    volume = 0.0 if log_box_volume is None else float(log_box_volume)
    return temperature * math.log(num_samples) + volume


def lagrange_terms(
    cql_gap: Tensor, log_alpha_prime: Tensor, cql_alpha: float, target_action_gap: float
) -> tuple[Tensor, Tensor, Tensor]:
    """The Lagrange form: critic penalty, multiplier loss, and the multiplier alpha' itself.

    alpha' = exp(log_alpha_prime) (clamped to [0, 1e6]) grows while the CQL gap (the difference less its
    logsumexp constant, see the module docstring) exceeds the target and shrinks below it; the critic sees alpha'
    as a constant and the multiplier sees the gap as one.
    """
    alpha_prime = log_alpha_prime.exp().clamp(0.0, 1e6)
    gap = cql_gap - target_action_gap
    critic_penalty = (alpha_prime.detach() * cql_alpha * gap).sum()
    multiplier_loss = -(alpha_prime * cql_alpha * gap.detach()).mean()
    return critic_penalty, multiplier_loss, alpha_prime


class CalQL(nn.Module):
    """The training-only state of Cal-QL: target critic, auxiliary actor, action box, Lagrange multiplier.

    Saved with the policy (so `lerobot-train --resume` continues exactly), never used to act.

    Args:
        critic: the online critic; its deep copy becomes the target network.
        settings: loss hyper-parameters.
        actor_hidden_dims: hidden sizes of the auxiliary actor (`policy_samples="actor"`).
        initial_temperature: starting entropy temperature of the actor.
    """

    def __init__(
        self,
        critic: EleganceCritic,
        settings: CalQLSettings,
        actor_hidden_dims: tuple[int, ...] = (256, 256),
        initial_temperature: float = 1.0,
    ):
        super().__init__()
        check_policy_samples(settings.policy_samples)
        self.settings = settings
        self.target_critic = copy.deepcopy(critic).requires_grad_(False)
        self.box = ActionBox(critic.chunk_length, critic.action_dim)
        self.actor = (
            TanhGaussianChunkActor(
                critic.feature_dim, critic.action_dim, critic.chunk_length, actor_hidden_dims, initial_temperature
            )
            if settings.policy_samples == "actor"
            else None
        )
        self.log_alpha_prime = nn.Parameter(torch.zeros(())) if settings.cql_lagrange else None
        self.target_entropy = (
            settings.actor_target_entropy
            if settings.actor_target_entropy is not None
            else -float(critic.chunk_length * critic.action_dim)
        )

    @torch.no_grad()
    def soft_update(self, critic: EleganceCritic, rate: float) -> None:
        """theta' <- (1 - rho) theta' + rho theta (and copy buffers)."""
        for target, online in zip(self.target_critic.parameters(), critic.parameters(), strict=True):
            target.lerp_(online.detach(), rate)
        for target, online in zip(self.target_critic.buffers(), critic.buffers(), strict=True):
            target.copy_(online)

    def _policy_samples(
        self, features: Tensor, base_candidates: Tensor | None, generator: torch.Generator | None
    ) -> tuple[Tensor, Tensor | None]:
        """(B, M, K, D) policy chunks at a state and their log-probabilities (None for base candidates)."""
        if self.actor is not None:
            return self.actor(features, self.settings.cql_num_samples, self.box, generator)
        if base_candidates is None:
            raise ValueError("policy_samples='base' needs base_candidates in the transitions")
        return base_candidates, None

    def loss(
        self, critic: EleganceCritic, batch: ChunkTransitions, generator: torch.Generator | None = None
    ) -> tuple[Tensor, dict[str, float]]:
        """Total loss (critic + actor + temperature + multiplier) and every diagnostic, for one batch."""
        s = self.settings
        batch_size = batch.actions.shape[0]
        embedding = critic.encode_state(batch.features)  # (B, E_dim), gradients reach the refinement head
        q_data = critic.q_from_embedding(embedding, batch.actions.unsqueeze(1))[..., 0]  # (E, B)

        with torch.no_grad():
            next_chunks, next_log_prob = self._policy_samples(batch.next_features, batch.next_base_candidates, generator)
            next_q = self.target_critic(batch.next_features, next_chunks).min(dim=0).values  # (B, M)
            target = td_target(batch.chunk_reward, next_q, batch.has_next, s.chunk_discount, s.max_target_backup)
            current_chunks, current_log_prob = self._policy_samples(batch.features, batch.base_candidates, generator)
        td_loss = (q_data - target.unsqueeze(0)).pow(2).mean(dim=1).sum()

        random_chunks = self.box.sample_uniform(batch_size, s.cql_num_samples, generator)
        q_random = critic.q_from_embedding(embedding, random_chunks)  # (E, B, M), all scored at s
        q_current = critic.q_from_embedding(embedding, current_chunks)
        q_next = critic.q_from_embedding(embedding, next_chunks)
        q_policy_mean = torch.cat([q_current, q_next], dim=-1).mean()
        q_current_raw, q_next_raw = q_current.detach(), q_next.detach()  # before the calibration lifts them
        bound_rate = torch.zeros(())
        if s.calql_calibration:
            q_current, rate_current = calibrate(q_current, batch.mc_return)
            q_next, rate_next = calibrate(q_next, batch.mc_return)
            bound_rate = (rate_current + rate_next) / 2
        if current_log_prob is not None:  # importance sampling: densities of the actor and of the box
            groups = [
                q_random - self.box.log_density(),
                q_next - next_log_prob.unsqueeze(0),
                q_current - current_log_prob.unsqueeze(0),
            ]
            log_box_volume = -self.box.log_density()
        else:
            groups = [q_random, q_data.unsqueeze(-1), q_next, q_current]
            log_box_volume = None
        ood_values = torch.cat(groups, dim=-1)  # (E, B, n)
        cql_diff = cql_difference(q_data, [ood_values], s.cql_temperature)  # (E,)
        cql_gap = cql_diff - logsumexp_constant(ood_values.shape[-1], s.cql_temperature, log_box_volume)  # (E,)

        if self.log_alpha_prime is not None:
            cql_penalty, multiplier_loss, alpha_prime = lagrange_terms(
                cql_gap, self.log_alpha_prime, s.cql_alpha, s.cql_target_action_gap
            )
            effective_alpha = s.cql_alpha * alpha_prime.detach()
        else:
            cql_penalty = s.cql_alpha * cql_diff.sum()
            multiplier_loss = torch.zeros((), device=cql_diff.device)
            effective_alpha = torch.tensor(s.cql_alpha)
        loss = td_loss + cql_penalty + multiplier_loss
        info = {
            "td_loss": td_loss.item(),
            "cql_diff": cql_diff.mean().item(),
            "cql_gap": cql_gap.mean().item(),
            "cql_std": ood_values.std().item(),
            "cql_penalty": cql_penalty.item(),
            "bound_rate": bound_rate.item(),
            "q_data": q_data.mean().item(),
            "q_data_std": q_data.std().item(),
            "q_ood_random": q_random.mean().item(),
            "q_policy": q_policy_mean.item(),
            "q_current": q_current_raw.mean().item(),
            "q_next": q_next_raw.mean().item(),
            "td_target": target.mean().item(),
            "mc_return": batch.mc_return.mean().item(),
            "cql_alpha": float(effective_alpha),
        }
        for head, (head_diff, head_gap) in enumerate(zip(cql_diff.tolist(), cql_gap.tolist(), strict=True)):
            info[f"cql_diff_head{head}"] = head_diff
            info[f"cql_gap_head{head}"] = head_gap
        if self.actor is not None:
            actor_loss, temperature_loss, actor_info = self._actor_losses(critic, embedding, batch.features, generator)
            loss = loss + actor_loss + temperature_loss
            info.update(actor_info)
        return loss, info

    def _actor_losses(
        self, critic: EleganceCritic, embedding: Tensor, features: Tensor, generator: torch.Generator | None
    ) -> tuple[Tensor, Tensor, dict[str, float]]:
        chunks, log_prob = self.actor(features, 1, self.box, generator)  # reparameterised
        q_actor = critic.q_from_embedding(embedding.detach(), chunks, frozen=True).min(dim=0).values  # (B, 1)
        temperature = self.actor.temperature
        actor_loss = (temperature.detach() * log_prob - q_actor).mean()
        temperature_loss = -(self.actor.log_temperature * (log_prob.detach() + self.target_entropy)).mean()
        info = {
            "actor_loss": actor_loss.item(),
            "actor_entropy": -log_prob.mean().item(),
            "actor_temperature": temperature.item(),
            "temperature_loss": temperature_loss.item(),
        }
        return actor_loss, temperature_loss, info
