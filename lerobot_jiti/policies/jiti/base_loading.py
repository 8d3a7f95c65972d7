"""Resolve, load and freeze the base policy, and its saved processors, the way LeRobot resolves `--policy.path`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import torch
from huggingface_hub import snapshot_download
from huggingface_hub.errors import HFValidationError, HfHubHTTPError, LocalEntryNotFoundError
from lerobot.configs import PreTrainedConfig
from lerobot.policies import PreTrainedPolicy
from lerobot.policies.factory import get_policy_class
from lerobot.processor import PolicyProcessorPipeline
from lerobot.processor.converters import (
    batch_to_transition,
    policy_action_to_transition,
    transition_to_batch,
    transition_to_policy_action,
)

PREPROCESSOR_FILE = "policy_preprocessor.json"
POSTPROCESSOR_FILE = "policy_postprocessor.json"
EMBEDDED_BASE_DIR = "base_policy"


def resolve_checkpoint_folder(path_or_repo_id: str, revision: str | None = None, what: str = "checkpoint") -> Path:
    """A local folder for `path_or_repo_id`: the folder itself, or a Hub snapshot (cached by huggingface_hub).

    Raises:
        FileNotFoundError: neither a local folder nor a reachable Hub repository, with what to do.
    """
    local = Path(path_or_repo_id).expanduser()
    if local.is_dir():
        return local.resolve()
    if local.exists():
        raise FileNotFoundError(f"{what} {path_or_repo_id!r} is a file; pass the checkpoint folder instead")
    try:
        return Path(snapshot_download(repo_id=str(path_or_repo_id), revision=revision))
    except (HFValidationError, HfHubHTTPError, LocalEntryNotFoundError, OSError, ValueError) as err:
        raise FileNotFoundError(
            f"{what} {path_or_repo_id!r} is not a local folder and could not be fetched from the Hugging Face "
            f"Hub ({type(err).__name__}: {err}). Pass an existing checkpoint folder (the one holding "
            "config.json and model.safetensors) or a Hub repo id you can reach."
        ) from err


def refer_to_embedded_base(config: dict[str, Any]) -> None:
    """Point a saved jiti config (its config.json as a dict) at the embedded `base_policy/` copy: the local path
    or Hub revision it was built from does not travel along with the checkpoint."""
    config.update(embed_base_policy=True, base_policy_path=EMBEDDED_BASE_DIR, base_policy_revision=None)


def embed_base_checkpoint(base_folder: Path, checkpoint_folder: Path) -> Path:
    """Copy the base policy's checkpoint into `checkpoint_folder/base_policy` (replacing an older copy), so the
    jiti checkpoint loads without the base's original path; its model card and Hub cache stay behind, and so does
    the `pretrained_path` a resumed training run writes into its config (a folder of the machine it ran on)."""
    target = checkpoint_folder / EMBEDDED_BASE_DIR
    if target.resolve() != base_folder.resolve():
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(base_folder, target, ignore=shutil.ignore_patterns("README.md", ".cache"))
    config_file = target / "config.json"
    if config_file.is_file():
        config = json.loads(config_file.read_text())
        if config.get("pretrained_path") is not None:
            config["pretrained_path"] = None
            config_file.write_text(json.dumps(config, indent=4))
    return target


def load_base_policy(path_or_repo_id: str, revision: str | None, device: str) -> PreTrainedPolicy:
    """Load the base policy with its own class, on `device`, frozen and in eval mode."""
    folder = resolve_checkpoint_folder(path_or_repo_id, revision, what="base policy")
    if not (folder / "config.json").is_file():
        raise FileNotFoundError(
            f"base policy folder {folder} has no config.json: it is not a LeRobot policy checkpoint "
            "(expected the `pretrained_model` folder written by lerobot-train or save_pretrained)"
        )
    try:
        base_config = PreTrainedConfig.from_pretrained(folder)
    except (ValueError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read the base policy config in {folder}: {err}") from err
    if base_config.type == "jiti":
        raise ValueError(
            f"{folder} is itself a jiti checkpoint; pass it as --policy.path (or --policy.critic_path), "
            "and give --policy.base_policy_path the policy it wraps"
        )
    base_config.device = device
    policy_cls = get_policy_class(base_config.type)
    try:
        base = policy_cls.from_pretrained(folder, config=base_config)
    except Exception as err:  # safetensors/torch errors are opaque: say which file and what to do
        raise ValueError(
            f"cannot load the {base_config.type} base policy weights from {folder}: {type(err).__name__}: {err}"
        ) from err
    check_weights_loaded(base, folder)
    base.eval()
    for param in base.parameters():
        param.requires_grad_(False)
    return base


def check_weights_loaded(base: PreTrainedPolicy, folder: Path) -> None:
    """Refuse a base whose weights are not the ones in `folder/model.safetensors`.

    LeRobot's pi0 / pi0.5 `from_pretrained` prints a line and returns the randomly initialised model when it
    cannot read the weights file; a jiti run would then wrap a random policy without a word. Three tensors of
    the file (first, middle and last by name) are compared with the loaded parameters, read one at a time.
    """
    from safetensors import safe_open

    weights_file = folder / "model.safetensors"
    if not weights_file.is_file():
        return
    loaded = base.state_dict()
    with safe_open(str(weights_file), framework="pt") as saved:
        names = sorted(name for name in saved.keys() if name in loaded)  # noqa: SIM118 (safe_open has no __iter__)
        if not names:
            raise ValueError(
                f"none of the tensors in {weights_file} matches a parameter of the {base.config.type} base policy: "
                "the file was written for another model or size; re-save the base with its own class"
            )
        for name in sorted({names[0], names[len(names) // 2], names[-1]}):
            if not torch.equal(saved.get_tensor(name).to(loaded[name].dtype), loaded[name].cpu()):
                raise ValueError(
                    f"the {base.config.type} base policy loaded from {folder} does not hold the weights of its "
                    f"model.safetensors ({name} differs): its loader fell back to other weights, e.g. random ones. "
                    "Check that the file is readable and was saved by this policy class"
                )


def load_processors(
    folder: Path, device: str | None
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """The pre/post-processor pipelines saved in a checkpoint folder, with the device step set to `device`."""
    for name in (PREPROCESSOR_FILE, POSTPROCESSOR_FILE):
        if not (folder / name).is_file():
            raise FileNotFoundError(
                f"{folder} has no {name}: the base policy checkpoint must include the processors written by "
                "lerobot-train (its normalization is what jiti reuses)"
            )
    overrides = {}
    if device is not None and _has_step(folder / PREPROCESSOR_FILE, "device_processor"):
        overrides = {"device_processor": {"device": device}}
    preprocessor = PolicyProcessorPipeline.from_pretrained(
        folder,
        config_filename=PREPROCESSOR_FILE,
        overrides=overrides,
        to_transition=batch_to_transition,
        to_output=transition_to_batch,
    )
    postprocessor = PolicyProcessorPipeline.from_pretrained(
        folder,
        config_filename=POSTPROCESSOR_FILE,
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    return preprocessor, postprocessor


def _has_step(pipeline_file: Path, registry_name: str) -> bool:
    steps = json.loads(pipeline_file.read_text()).get("steps", [])
    return any(step.get("registry_name") == registry_name for step in steps)
