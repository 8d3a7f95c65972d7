"""Cal-QL: every loss term against hand-computed values, and a learning test on a known reward."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lerobot_jiti.critic.calql import (
    CalQL,
    CalQLSettings,
    ChunkTransitions,
    calibrate,
    cql_difference,
    lagrange_terms,
    td_target,
)
from lerobot_jiti.critic.networks import EleganceCritic
from lerobot_jiti.critic.returns import binary_rewards, chunk_rewards, monte_carlo_returns


def test_chunk_reward_discounts_and_drops_padding():
    rewards = torch.tensor([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    pad = torch.tensor([[False, False, True], [False, False, False]])
    assert chunk_rewards(rewards, pad, 0.5).tolist() == [1.0, 0.5 + 0.25]
    assert chunk_rewards(rewards, None, 0.5).tolist() == [1.25, 0.75]


def test_monte_carlo_returns_restart_at_every_episode():
    returns = monte_carlo_returns(np.array([0, 1, 0, 1, 1]), np.array([0, 0, 0, 1, 1]), 0.5)
    np.testing.assert_allclose(returns, [0.5, 1.0, 0.0, 1.5, 1.0])


def test_monte_carlo_return_equals_the_chunked_sum():
    """V(s_t) = sum_j gamma^{jK} R_{t+jK}: the chunk discounting and the per-step sum agree."""
    rng = np.random.default_rng(0)
    rewards, gamma, k = rng.random(23), 0.9, 4
    returns = monte_carlo_returns(rewards, np.zeros(23, dtype=int), gamma)
    chunked = sum(
        gamma ** (j * k) * sum(gamma**i * rewards[j * k + i] for i in range(k) if j * k + i < 23)
        for j in range(6)
    )
    assert returns[0] == pytest.approx(chunked, rel=1e-5)


def test_binary_rewards_mark_the_last_frame_of_successful_episodes():
    episodes = np.array([0, 0, 1, 1, 1, 2])
    assert binary_rewards(episodes, {1, 2}).tolist() == [0, 0, 0, 0, 1, 1]


def test_td_target_uses_gamma_to_the_k_and_the_max_backup():
    reward = torch.tensor([1.0, 2.0])
    next_q = torch.tensor([[0.5, 2.0], [3.0, 1.0]])
    has_next = torch.tensor([True, False])
    chunk_discount = 0.9**2
    assert td_target(reward, next_q, has_next, chunk_discount).tolist() == pytest.approx([1 + 0.81 * 2.0, 2.0])
    assert td_target(reward, next_q, has_next, chunk_discount, max_backup=False).tolist() == pytest.approx(
        [1 + 0.81 * 0.5, 2.0]
    )
    assert CalQLSettings(discount=0.9, critic_chunk_length=2).chunk_discount == pytest.approx(0.81)


def test_calibration_lifts_policy_values_to_the_mc_return():
    q = torch.tensor([[[0.0, 2.0], [-1.0, -3.0]]])  # (E=1, B=2, M=2)
    lifted, rate = calibrate(q, torch.tensor([1.0, -2.0]))
    assert lifted.tolist() == [[[1.0, 2.0], [-1.0, -2.0]]]
    assert rate.item() == pytest.approx(0.5)


def test_cql_difference_is_logsumexp_minus_data():
    q_data = torch.tensor([[0.0, 1.0]])
    groups = [torch.tensor([[[0.0, math.log(3)], [1.0, 1.0]]])]
    expected = (math.log(4) + (1 + math.log(2) - 1)) / 2
    assert cql_difference(q_data, groups).item() == pytest.approx(expected)
    # temperature: temp * logsumexp(q / temp)
    assert cql_difference(q_data[:, :1], [groups[0][:, :1]], temperature=2.0).item() == pytest.approx(
        2 * math.log(1 + math.exp(math.log(3) / 2))
    )


def test_lagrange_multiplier_grows_while_the_gap_is_exceeded():
    cql_diff = torch.tensor([1.5, 0.5], requires_grad=True)
    log_alpha = torch.tensor(math.log(2.0), requires_grad=True)
    penalty, multiplier_loss, alpha_prime = lagrange_terms(cql_diff, log_alpha, cql_alpha=5.0, target_action_gap=0.5)
    assert alpha_prime.item() == pytest.approx(2.0)
    assert penalty.item() == pytest.approx(2 * 5 * (1.0 + 0.0))
    assert multiplier_loss.item() == pytest.approx(-2 * 5 * 0.5)
    (penalty + multiplier_loss).backward()
    assert cql_diff.grad.tolist() == pytest.approx([10.0, 10.0])  # alpha' * alpha, multiplier held constant
    assert log_alpha.grad.item() == pytest.approx(-5.0)  # gradient descent raises log alpha'
    below = lagrange_terms(torch.tensor([0.0]), torch.tensor(0.0, requires_grad=True), 5.0, 0.5)[1]
    assert below.item() == pytest.approx(2.5)  # below the gap: descending lowers alpha'


def _constant_critic(value: float, feature_dim: int = 3, action_dim: int = 2, k: int = 2) -> EleganceCritic:
    critic = EleganceCritic(feature_dim, action_dim, k, hidden_dims=(8,), ensemble_size=2)
    with torch.no_grad():
        for head in critic.q_heads:
            head[-1].weight.zero_()
            head[-1].bias.fill_(value)
    return critic


def _zero_transitions(size: int, k: int, action_dim: int, base_candidates: int = 0) -> ChunkTransitions:
    """`size` transitions of zero chunks and rewards whose V_mu (-10) lies below every Q, so the calibration lifts
    nothing; with `base_candidates` > 0, that many random chunks in [-1, 1] per state as the base's."""
    candidates = next_candidates = None
    if base_candidates:
        candidates = torch.rand(size, base_candidates, k, action_dim) * 2 - 1
        next_candidates = torch.rand(size, base_candidates, k, action_dim) * 2 - 1
    return ChunkTransitions(
        features=torch.randn(size, 3),
        next_features=torch.randn(size, 3),
        actions=torch.zeros(size, k, action_dim),
        chunk_reward=torch.zeros(size),
        has_next=torch.ones(size, dtype=torch.bool),
        mc_return=torch.full((size,), -10.0),
        base_candidates=candidates,
        next_base_candidates=next_candidates,
    )


def test_full_loss_on_a_fixed_batch_matches_hand_computation():
    """Constant critics make every term computable by hand: Q = 0 online, Q' = 2 target."""
    settings = CalQLSettings(discount=0.9, critic_chunk_length=2, cql_alpha=5.0, cql_num_samples=3, policy_samples="base")
    critic = _constant_critic(0.0)
    calql = CalQL(critic, settings)
    with torch.no_grad():
        for head in calql.target_critic.q_heads:
            head[-1].bias.fill_(2.0)
    batch = ChunkTransitions(
        features=torch.randn(2, 3),
        next_features=torch.randn(2, 3),
        actions=torch.zeros(2, 2, 2),
        chunk_reward=torch.tensor([1.0, 0.0]),
        has_next=torch.tensor([True, False]),
        mc_return=torch.tensor([1.0, -1.0]),
        base_candidates=torch.randn(2, 3, 2, 2),
        next_base_candidates=torch.randn(2, 3, 2, 2),
    )
    loss, info = calql.loss(critic, batch)
    targets = [1 + 0.81 * 2.0, 0.0]
    td = 2 * (targets[0] ** 2 + targets[1] ** 2) / 2  # two heads, mean over the batch
    # no densities: logsumexp over 3 random + the data chunk + 3 next + 3 current, policy ones lifted to V_mu
    lse_row0 = math.log(3 + 1 + 6 * math.e)  # V_mu = 1 lifts the 6 policy values from 0 to 1
    lse_row1 = math.log(10)  # V_mu = -1 lifts nothing
    diff = (lse_row0 + lse_row1) / 2
    assert info["td_loss"] == pytest.approx(td, rel=1e-5)
    assert info["cql_diff"] == pytest.approx(diff, rel=1e-5)
    assert info["bound_rate"] == pytest.approx(0.5)
    assert loss.item() == pytest.approx(td + 5.0 * 2 * diff, rel=1e-5)


def test_actor_source_uses_importance_weights_and_trains_actor_and_temperature():
    settings = CalQLSettings(discount=0.9, critic_chunk_length=2, cql_num_samples=4, policy_samples="actor", cql_lagrange=True)
    critic = EleganceCritic(3, 2, 2, hidden_dims=(8,))
    calql = CalQL(critic, settings, actor_hidden_dims=(8,))
    batch = ChunkTransitions(
        features=torch.randn(5, 3),
        next_features=torch.randn(5, 3),
        actions=torch.rand(5, 2, 2) * 2 - 1,
        chunk_reward=torch.rand(5),
        has_next=torch.ones(5, dtype=torch.bool),
        mc_return=torch.zeros(5),
    )
    loss, info = calql.loss(critic, batch, torch.Generator().manual_seed(0))
    loss.backward()
    for name in ("actor_entropy", "actor_temperature", "bound_rate", "q_ood_random", "q_policy", "cql_alpha"):
        assert name in info
    assert calql.actor.log_temperature.grad is not None and calql.log_alpha_prime.grad is not None
    assert all(p.grad is None for p in calql.target_critic.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in calql.actor.net.parameters())


def test_actor_source_weights_each_ood_sample_by_its_density():
    """With Q = 0 everywhere the CQL difference is the logsumexp of the negative log-densities alone: >= log M -
    log U from the M uniform chunks (U = 0.5^(K*D) on the [-1, 1] box), where the unweighted logsumexp over the
    same 3 M samples would be log 3M."""
    num_samples, k, action_dim = 4, 2, 2
    settings = CalQLSettings(discount=0.9, critic_chunk_length=k, cql_num_samples=num_samples, policy_samples="actor")
    critic = _constant_critic(0.0, action_dim=action_dim, k=k)
    calql = CalQL(critic, settings, actor_hidden_dims=(8,))
    batch = _zero_transitions(5, k, action_dim)
    _, info = calql.loss(critic, batch, torch.Generator().manual_seed(0))
    assert calql.box.log_density().item() == pytest.approx(-k * action_dim * math.log(2))
    assert info["cql_diff"] >= math.log(num_samples) + k * action_dim * math.log(2) - 1e-5
    assert info["cql_diff"] > math.log(3 * num_samples) + 1.0


def test_actor_loss_does_not_train_the_critic():
    settings = CalQLSettings(discount=0.9, critic_chunk_length=2, cql_num_samples=2, cql_alpha=0.0)
    critic = EleganceCritic(3, 2, 2, hidden_dims=(8,))
    calql = CalQL(critic, settings, actor_hidden_dims=(8,))
    embedding = critic.encode_state(torch.randn(4, 3))
    actor_loss, _, _ = calql._actor_losses(critic, embedding, torch.randn(4, 3), None)
    actor_loss.backward()
    assert all(p.grad is None for p in critic.parameters())


def test_soft_update_moves_the_target_by_rho():
    critic = _constant_critic(1.0)
    calql = CalQL(critic, CalQLSettings(critic_chunk_length=2, policy_samples="base"))
    with torch.no_grad():
        critic.q_heads[0][-1].bias.fill_(3.0)
    calql.soft_update(critic, 0.25)
    assert calql.target_critic.q_heads[0][-1].bias.item() == pytest.approx(1.0 + 0.25 * 2.0)


@pytest.mark.parametrize("policy_samples", ["actor", "base"])
def test_critic_learns_to_rank_held_out_chunks(policy_samples):
    """Mixed-quality data whose chunk reward is exp(-|A - A*(s)|^2): the critic must rank unseen pairs."""
    from lerobot_jiti.testing.ranking_task import SyntheticRankingTask

    torch.manual_seed(0)
    task = SyntheticRankingTask()
    critic = EleganceCritic(task.feature_dim, task.action_dim, task.chunk_length, hidden_dims=(64, 64),
                            state_embedding_dim=64)
    settings = CalQLSettings(discount=0.9, critic_chunk_length=task.chunk_length, cql_alpha=0.5, cql_num_samples=4,
                             policy_samples=policy_samples)
    calql = CalQL(critic, settings, actor_hidden_dims=(64,))
    calql.box.set(task.actions.amin(dim=0), task.actions.amax(dim=0))
    optimizer = torch.optim.Adam([*critic.parameters(), *calql.parameters()], lr=1e-3)
    generator = torch.Generator().manual_seed(0)
    for _ in range(600):  # pairwise accuracy 0.94 for both sample sources (0.92-0.94 after 400)
        loss, _ = calql.loss(critic, task.batch(generator), generator)  # 4 distinct base candidates per state
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        calql.soft_update(critic, 5e-3)
    accuracy = task.pairwise_accuracy(critic)
    print(f"pairwise accuracy ({policy_samples}): {accuracy:.3f}")
    assert accuracy > 0.9, accuracy


@pytest.mark.parametrize("policy_samples", ["actor", "base"])
def test_cql_gap_is_the_difference_less_its_logsumexp_constant(policy_samples):
    """The logged gap is the CQL difference less c = log n (+ the box's log-volume with densities): for a critic
    that values every chunk alike it is ~0 (exactly 0 in the plain form), while the difference carries c, ~ +50
    with densities at K = 10, D = 7."""
    k, action_dim, num_samples = 10, 7, 4
    settings = CalQLSettings(critic_chunk_length=k, cql_num_samples=num_samples, policy_samples=policy_samples)
    critic = _constant_critic(0.3, action_dim=action_dim, k=k)
    calql = CalQL(critic, settings, actor_hidden_dims=(8,))
    batch = _zero_transitions(6, k, action_dim, base_candidates=num_samples)
    _, info = calql.loss(critic, batch, torch.Generator().manual_seed(0))
    if policy_samples == "base":
        constant = math.log(3 * num_samples + 1)
        assert info["cql_gap"] == pytest.approx(0.0, abs=1e-5)
    else:
        constant = math.log(3 * num_samples) + k * action_dim * math.log(2)
        assert info["cql_diff"] > 40
        # the actor's samples are denser than uniform, so their importance weights add little: gap ~ -log 3
        assert -math.log(3) - 1e-4 <= info["cql_gap"] < 1.0
    assert info["cql_gap"] == pytest.approx(info["cql_diff"] - constant, abs=1e-4)
    assert {"cql_std", "q_current", "q_next", "q_data_std", "cql_gap_head0", "cql_diff_head1"} <= info.keys()


def test_lagrange_multiplier_does_not_grow_for_a_critic_that_cannot_tell_chunks_apart():
    """At initialisation (Q alike everywhere) the gap is below the paper's 0.5, so alpha' shrinks; with the raw
    difference (~ +50 at K = 10, D = 7) it would grow from the first step whatever the critic learns."""
    k, action_dim = 10, 7
    settings = CalQLSettings(critic_chunk_length=k, cql_num_samples=4, policy_samples="actor", cql_lagrange=True)
    critic = _constant_critic(0.0, action_dim=action_dim, k=k)
    calql = CalQL(critic, settings, actor_hidden_dims=(8,))
    batch = _zero_transitions(6, k, action_dim)
    loss, info = calql.loss(critic, batch, torch.Generator().manual_seed(0))
    loss.backward()
    assert info["cql_gap"] < settings.cql_target_action_gap < info["cql_diff"]
    # d(multiplier loss)/d(log alpha') = -alpha' * alpha * (gap - target) > 0: gradient descent lowers alpha'
    assert calql.log_alpha_prime.grad.item() > 0


def test_calql_settings_are_the_config_fields_of_the_same_names():
    """One source of truth: every loss setting is the JitiConfig field of its name, with the same default, and
    `calql_settings()` copies each one (a changed config value reaches the loss)."""
    from dataclasses import fields

    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig

    config_defaults = {field.name: field.default for field in fields(JitiConfig)}
    for setting in fields(CalQLSettings):
        assert setting.name in config_defaults, f"CalQLSettings.{setting.name} is no JitiConfig field"
        assert setting.default == config_defaults[setting.name], setting.name
    config = JitiConfig(base_policy_path="unused", critic_chunk_length=3, cql_num_samples=7, cql_temperature=2.0)
    settings = config.calql_settings()
    assert (settings.critic_chunk_length, settings.cql_num_samples, settings.cql_temperature) == (3, 7, 2.0)
