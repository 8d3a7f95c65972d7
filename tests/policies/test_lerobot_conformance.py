"""LeRobot's generic policy checks, run against `jiti`.

Re-written from LeRobot 0.6.1's `tests/policies/test_policies.py` (Apache-2.0, (c) The HuggingFace Inc. team),
which cannot run here as is: it downloads Hub datasets and builds every policy from defaults, while a jiti policy
needs a base to wrap. Each of its checks appears below in the same order, adapted only to pass the base (the tiny
offline SmolVLA) and a local dataset; a check that does not apply to jiti is kept as a skipped case saying why.
"""

from __future__ import annotations

import inspect
from copy import deepcopy
from pathlib import Path

import pytest
import torch
from lerobot.configs.default import DatasetConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.configs.types import FeatureType
from lerobot.datasets.factory import make_dataset
from lerobot.optim.factory import make_optimizer_and_scheduler
from lerobot.policies.factory import (
    get_policy_class,
    make_policy,
    make_policy_config,
    make_pre_post_processors,
)
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.feature_utils import dataset_to_policy_features
from lerobot.utils.import_utils import register_third_party_plugins

REPO_ID = "local/jiti_synthetic"


@pytest.fixture(scope="module", autouse=True)
def registered_plugins() -> None:
    """What every lerobot-* command does first: import the installed plugins (lerobot_policy_jiti among them)."""
    register_third_party_plugins()


def jiti_config(base: Path, **settings):
    return make_policy_config("jiti", base_policy_path=str(base), push_to_hub=False, device="cpu", seed=0,
                              critic_chunk_length=3, critic_errors="raise", **settings)


def test_get_policy_and_config_classes(tiny_smolvla):
    """LeRobot's factory finds the plugin's classes, and the policy's `config` annotation is the config class
    itself (a string under `from __future__ import annotations` would fail `issubclass`)."""
    policy_cls = get_policy_class("jiti")
    policy_cfg = jiti_config(tiny_smolvla)
    assert policy_cls.name == "jiti"
    assert issubclass(policy_cfg.__class__, inspect.signature(policy_cls.__init__).parameters["config"].annotation)


def _train_config(base: Path, dataset: Path) -> TrainPipelineConfig:
    config = TrainPipelineConfig(dataset=DatasetConfig(repo_id=REPO_ID, root=str(dataset)), policy=jiti_config(base),
                                 batch_size=4)
    config.validate()
    return config


def test_policy(tiny_smolvla, reward_dataset):
    """Make the policy from a training config and its dataset, run `forward` on a training batch without changing
    the batch, then `select_action` on an observation without changing it. LeRobot's version steps a Hub env
    (pusht, aloha) with the action; jiti's env runs are tests/cli/test_lerobot_eval.py and
    test_libero_elegant_eval.py, so an observation frame of the same dataset stands in for the env here."""
    train_cfg = _train_config(tiny_smolvla, reward_dataset)
    dataset = make_dataset(train_cfg)
    preprocessor, _ = make_pre_post_processors(train_cfg.policy, train_cfg.policy.pretrained_path)
    policy = make_policy(train_cfg.policy, ds_meta=dataset.meta)
    assert isinstance(policy, PreTrainedPolicy)
    loader = torch.utils.data.DataLoader(dataset, batch_size=2, shuffle=True, drop_last=True,
                                         generator=torch.Generator().manual_seed(0))
    batch = preprocessor(next(iter(loader)))
    batch_ = deepcopy(batch)
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    assert set(batch) == set(batch_), "Batch keys are not the same after a forward pass."
    assert all(torch.equal(batch[k], batch_[k]) if isinstance(batch[k], torch.Tensor) else batch[k] == batch_[k]
               for k in batch), "Batch values are not the same after a forward pass."

    policy.reset()
    observation = {k: v[:, 0] if isinstance(v, torch.Tensor) and k.startswith("observation.") and v.ndim > 2
                   and not k.startswith("observation.language") else v
                   for k, v in batch.items() if not k.endswith("_is_pad") and k != "action"}
    observation_ = deepcopy(observation)
    with torch.inference_mode():
        action = policy.select_action(observation)
    assert action.shape == (2, policy.config.output_features["action"].shape[0])
    assert set(observation) == set(observation_), "Observation batch keys are not the same after a forward pass."
    assert all(torch.equal(observation[k], observation_[k]) if isinstance(observation[k], torch.Tensor)
               else observation[k] == observation_[k] for k in observation), "Observation values changed."


@pytest.mark.skip(reason="ACT-specific in LeRobot (the backbone's learning rate); jiti's optimizer groups are "
                  "checked by tests/policies/test_critic_training.py::test_optimizer_groups_carry_the_papers_learning_rates")
def test_act_backbone_lr():
    """Kept for the mapping to LeRobot's file; see the skip reason."""


def test_policy_defaults(tiny_smolvla, reward_dataset):
    """The policy builds from its defaults (plus the required base) with a dataset's features; jiti then adopts
    the base's own input/output features, since it consumes and produces exactly what the base does."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    policy_cls = get_policy_class("jiti")
    policy_cfg = make_policy_config("jiti", base_policy_path=str(tiny_smolvla))
    features = dataset_to_policy_features(LeRobotDatasetMetadata(REPO_ID, root=reward_dataset).features)
    policy_cfg.output_features = {key: ft for key, ft in features.items() if ft.type is FeatureType.ACTION}
    policy_cfg.input_features = {key: ft for key, ft in features.items() if key not in policy_cfg.output_features}
    policy = policy_cls(policy_cfg)
    assert policy.config.input_features == policy.base.config.input_features
    assert policy.config.n_action_steps == policy.base.config.n_action_steps


def test_save_and_load_pretrained(tiny_smolvla, tmp_path):
    policy_cls = get_policy_class("jiti")
    policy_cfg = jiti_config(tiny_smolvla)
    policy = policy_cls(policy_cfg)
    policy.to(policy_cfg.device)
    save_dir = tmp_path / f"test_save_and_load_pretrained_{policy_cls.__name__}"
    policy.save_pretrained(save_dir)
    loaded_policy = policy_cls.from_pretrained(save_dir, config=policy_cfg)
    torch.testing.assert_close(list(policy.parameters()), list(loaded_policy.parameters()), rtol=0, atol=0)
    torch.testing.assert_close(list(policy.calql.parameters()), list(loaded_policy.calql.parameters()), rtol=0, atol=0)


@pytest.mark.skip(reason="checks ACTConfig's robot_state_feature / action_feature with split keys, not a policy; "
                  "jiti has no features of its own (it mirrors its base's)")
def test_multikey_construction():
    """Kept for the mapping to LeRobot's file; see the skip reason."""


@pytest.mark.skip(reason="compares LeRobot's own policies to artifacts in LeRobot's repository; jiti's equivalent is "
                  "tests/policies/test_golden_decisions.py (recorded actions, q traces and choices)")
def test_backward_compatibility():
    """Kept for the mapping to LeRobot's file; see the skip reason."""


@pytest.mark.skip(reason="ACT's temporal ensembler; jiti executes whole chunks (n_action_steps) like its base")
def test_act_temporal_ensembler():
    """Kept for the mapping to LeRobot's file; see the skip reason."""


def test_stats_harness_steps_through_one_chunk(tiny_smolvla, reward_dataset):
    """What LeRobot's artifact harness (`tests/artifacts/policies/save_policy_to_safetensors.py`) does with a policy:
    one forward/backward and optimizer step on a training batch, then `select_action` on raw observation frames
    `config.n_action_steps` times. jiti has that field (the base's value), and the harness's loop pops one whole
    chunk, deciding once."""
    torch.manual_seed(1337)
    train_cfg = _train_config(tiny_smolvla, reward_dataset)
    dataset = make_dataset(train_cfg)
    preprocessor, _ = make_pre_post_processors(train_cfg.policy, train_cfg.policy.pretrained_path)
    policy = make_policy(train_cfg.policy, ds_meta=dataset.meta)
    policy.train()
    optimizer, _ = make_optimizer_and_scheduler(train_cfg, policy)
    loader = torch.utils.data.DataLoader(dataset, num_workers=0, batch_size=train_cfg.batch_size, shuffle=False)
    loss, output = policy.forward(preprocessor(next(iter(loader))))
    loss.backward()
    trained = [p for p in policy.parameters() if p.requires_grad]
    assert trained and all(p.grad is not None for p in policy.critic.q_heads.parameters())
    before = [p.detach().clone() for p in policy.critic.q_heads.parameters()]
    optimizer.step()
    assert any(not torch.equal(a, b) for a, b in zip(before, policy.critic.q_heads.parameters(), strict=True))
    optimizer.zero_grad()
    policy.reset()
    dataset.delta_indices = None
    frames = preprocessor(next(iter(loader)))
    observation = {k: v for k, v in frames.items() if k.startswith("observation") and not k.endswith("_is_pad")}
    steps = train_cfg.policy.n_action_steps
    assert steps == policy.base.config.n_action_steps
    actions = [policy.select_action(dict(observation)) for _ in range(steps)]
    assert len(actions) == steps and policy.episode_statistics[0]["decisions"] == 1


def test_predict_action_chunk_returns_the_executed_rows(tmp_path):
    """A jiti chunk is the H = n_action_steps rows it decides on and executes (the base's chunk_size rows past H
    are never scored): what LeRobot's async policy server slices to `actions_per_chunk`."""
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla
    from tests.sampling.test_samplers import smolvla_batch

    base_folder = build_tiny_smolvla(tmp_path / "base", chunk_size=16, n_action_steps=6)
    policy = get_policy_class("jiti")(jiti_config(base_folder, mode="full", num_candidates=3))
    chunk = policy.predict_action_chunk(smolvla_batch(base_folder))
    base = policy.base.config
    assert (base.chunk_size, base.n_action_steps) == (16, 6)  # the case that matters: the base's chunk is longer
    assert policy.base.predict_action_chunk(smolvla_batch(base_folder)).shape[1] == 16
    assert chunk.shape == (2, base.n_action_steps, policy.config.output_features["action"].shape[0])
    torch.testing.assert_close(chunk, policy.last_decision.chunk)
