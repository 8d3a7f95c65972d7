"""Reading and writing jiti checkpoints, in one place.

A jiti checkpoint is a LeRobot policy folder: `config.json`, `model.safetensors` (the critic, `critic.*`, and
Cal-QL's training state, `calql.*`: target critic, actor, action box, Lagrange multiplier), the base's
processors, a model card, and with `embed_base_policy` the base itself under `base_policy/`. Every read fails
with a message that says what is wrong with the file, before anything is built from it.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from huggingface_hub.constants import CONFIG_NAME, SAFETENSORS_SINGLE_FILE
from lerobot.configs import PreTrainedConfig
from safetensors import safe_open
from safetensors.torch import load_file
from torch import Tensor

from lerobot_jiti.atomic import atomic_write_text
from lerobot_jiti.critic.calql import CalQL
from lerobot_jiti.critic.networks import EleganceCritic
from lerobot_jiti.policies.jiti.base_loading import (
    embed_base_checkpoint,
    load_processors,
    refer_to_embedded_base,
    resolve_checkpoint_folder,
)
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig, JitiSettingsError, reading_saved_config
from lerobot_jiti.policies.jiti.model_card import build_model_card

logger = logging.getLogger(__name__)

#: config fields that define a trained critic, its architecture and what it reads: a critic is loaded only into a
#: policy that has the same ones (`--policy.critic_path`, or `--policy.path` with command-line overrides). Some would
#: fail as a weight-size mismatch deep inside torch; others (the time scale, the feature source, an equal-sized
#: refinement model) would fit and silently misread every input.
CRITIC_DEFINITION_FIELDS = (
    "critic_chunk_length", "critic_action_dim", "critic_feature_dim", "critic_feature_source", "critic_time_scale",
    "critic_refinement", "critic_refinement_model", "critic_refinement_tokens", "critic_state_embedding_dim",
    "critic_hidden_dims", "critic_ensemble_size", "critic_layer_norm",
)


def read_jiti_config(folder: Path) -> JitiConfig:
    """The `JitiConfig` of a checkpoint folder; refuses folders without one or holding another policy type."""
    if not (folder / CONFIG_NAME).is_file():
        raise FileNotFoundError(f"{folder} has no {CONFIG_NAME}: not a jiti checkpoint folder")
    try:
        with reading_saved_config():
            config = PreTrainedConfig.from_pretrained(folder)
    except (ValueError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read the jiti config in {folder}: {err}") from err
    if not isinstance(config, JitiConfig):
        raise ValueError(f"{folder} holds a {config.type!r} policy, not a jiti checkpoint")
    return config


def _comparable(value: object) -> object:
    """One form for a JSON list and a config tuple (a config read from JSON holds lists), compared and shown."""
    return list(value) if isinstance(value, list | tuple) else value


def critic_definition_mismatches(trained: JitiConfig, config: JitiConfig) -> dict[str, str]:
    """`{field: "critic <trained value> vs this policy <given value>"}` for every `CRITIC_DEFINITION_FIELDS` entry
    where `config` differs from the config the critic was trained with. A base-derived size that `config` leaves
    unset (None) is checked at construction instead, against the base. `critic_feature_source="auto"` matches
    either explicit source: which one it resolves to depends on the base, and a base whose features have another
    size than the critic's is refused by `critic_feature_dim`."""
    mismatches = {}
    for field in CRITIC_DEFINITION_FIELDS:
        saved, given = _comparable(getattr(trained, field)), _comparable(getattr(config, field))
        unset_size = field in ("critic_feature_dim", "critic_action_dim") and given is None
        auto_source = field == "critic_feature_source" and "auto" in (saved, given)
        if saved != given and not unset_size and not auto_source:
            mismatches[field] = f"critic {saved} vs this policy {given}"
    return mismatches


def _listed(mismatches: dict[str, str]) -> str:
    return "; ".join(f"{field}: {difference}" for field, difference in mismatches.items())


def check_same_critic_definition(saved: JitiConfig, config: JitiConfig, folder: Path) -> None:
    """Refuse command-line overrides (`--policy.path=... --policy.<field>=...`) of what defines the checkpoint's
    critic. LeRobot's scripts apply them to the saved config before building the policy; without this check, a
    size mismatch would fail inside torch, and another time scale or feature source would load and silently
    misread every input."""
    mismatches = critic_definition_mismatches(saved, config)
    if mismatches:
        flags = ", ".join(f"--policy.{field}" for field in mismatches)
        raise JitiSettingsError(
            f"the critic of {folder} was trained with other settings than this command gives "
            f"({_listed(mismatches)}): remove {flags} (the checkpoint's own values apply), or train a critic "
            "with the settings you want"
        )


def check_safetensors(path: Path) -> None:
    """Fail clearly on a missing or unreadable weights file (reads the header only)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: the checkpoint has no weights file")
    try:
        with safe_open(str(path), framework="pt"):
            pass
    except Exception as err:  # safetensors raises its own opaque error types
        raise ValueError(
            f"cannot read {path} ({type(err).__name__}: {err}); the file is corrupt or truncated: "
            "re-download or re-save the checkpoint"
        ) from err


def read_safetensors(path: Path) -> dict[str, Tensor]:
    """All tensors of a weights file, after `check_safetensors`."""
    check_safetensors(path)
    try:
        return load_file(str(path))
    except Exception as err:  # a valid header with truncated data fails only here
        raise ValueError(
            f"cannot read {path} ({type(err).__name__}: {err}); the file is corrupt or truncated: "
            "re-download or re-save the checkpoint"
        ) from err


def critic_checkpoint_weights(critic_path: str, config: JitiConfig) -> Path:
    """The weights file of the jiti checkpoint `critic_path` (`--policy.critic_path`), after checking that its
    critic was built as `config` builds one (`CRITIC_DEFINITION_FIELDS`: K, action and feature size, time input,
    feature source, network)."""
    folder = resolve_checkpoint_folder(critic_path, what="critic checkpoint")
    mismatches = critic_definition_mismatches(read_jiti_config(folder), config)
    if mismatches:
        raise JitiSettingsError(
            f"critic checkpoint {critic_path!r} does not match this policy ({_listed(mismatches)}). "
            "Give the flags the critic was trained with, or train a critic for this base and these settings."
        )
    return folder / SAFETENSORS_SINGLE_FILE


def load_critic_state(critic: EleganceCritic, calql: CalQL, weights: Path) -> None:
    """Load the `critic.*` tensors of a jiti weights file into `critic`, and Cal-QL's training state
    (`calql.*`) into `calql` when the file has one built the same way (else the target restarts from the critic)."""
    state = read_safetensors(weights)
    critic_state = {k.removeprefix("critic."): v for k, v in state.items() if k.startswith("critic.")}
    try:
        critic.load_state_dict(critic_state, strict=True)
    except RuntimeError as err:
        raise ValueError(f"critic weights in {weights} do not fit the critic this config builds: {err}") from err
    training_state = {k.removeprefix("calql."): v for k, v in state.items() if k.startswith("calql.")}
    try:
        calql.load_state_dict(training_state, strict=True)
    except RuntimeError:
        logger.info("No matching Cal-QL training state in %s: the target critic restarts from the critic", weights)
        calql.target_critic.load_state_dict(critic.state_dict())


def save_checkpoint_extras(config: JitiConfig, save_directory: Path) -> None:
    """What a jiti folder holds beside LeRobot's config and weights: the model card (README.md, readable offline;
    a Hub push replaces it by one naming the training dataset), the base's processors (what `lerobot-eval` and
    `lerobot-rollout` load with the policy), and with `embed_base_policy` the base itself, the saved config then
    naming the embedded copy instead of this machine's path."""
    build_model_card(config, None, None, None, None).save(save_directory / "README.md")
    base_folder = resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision)
    preprocessor, postprocessor = load_processors(base_folder, device=None)
    preprocessor.save_pretrained(save_directory)
    postprocessor.save_pretrained(save_directory)
    if config.embed_base_policy:
        embed_base_checkpoint(base_folder, save_directory)
        config_file = save_directory / CONFIG_NAME
        saved = json.loads(config_file.read_text())
        refer_to_embedded_base(saved)
        atomic_write_text(config_file, json.dumps(saved, indent=4))
