"""Every use of LeRobot's private API, in one place.

The plugin wraps LeRobot's policies without retraining or forking them, and a few things it needs are not public
in LeRobot 0.6: SmolVLA's batch preparation and pi-aloha action encoding (the shared-prefix sampler re-runs
SmolVLA's own steps), the diffusion model's global conditioning (encoded once, denoised N times) and its size, the
normalizer's action normalization (the critic's action box), and LeRobot's lazy async vector env. Each is reached
only through a function here; `missing_internals()` checks all of them against the installed LeRobot, and
tests/test_lerobot_compat.py fails loudly, naming what changed, when a LeRobot release moves one.
"""

from __future__ import annotations

import importlib
import inspect
from importlib.metadata import version
from typing import Any

from torch import Tensor

#: the LeRobot release line these internals were read from (pyproject pins lerobot to it)
TESTED_LEROBOT = "0.6"

#: (module, attribute path, what the plugin uses it for): every private name this module reaches
INTERNALS: tuple[tuple[str, str, str], ...] = (
    ("lerobot.policies.smolvla.modeling_smolvla", "SmolVLAPolicy._prepare_batch",
     "the SmolVLA shared-prefix sampler prepares a batch as SmolVLA's predict_action_chunk does"),
    ("lerobot.policies.smolvla.modeling_smolvla", "SmolVLAPolicy._pi_aloha_encode_actions",
     "the SmolVLA sampler maps decoded chunks to pi-aloha actions as SmolVLA does"),
    ("lerobot.policies.diffusion.modeling_diffusion", "DiffusionModel._prepare_global_conditioning",
     "the diffusion sampler encodes the observation history once per decision"),
    ("lerobot.policies.diffusion.modeling_diffusion", "DiffusionConditionalUnet1d.__init__:mid_modules",
     "the diffusion sampler reads the global conditioning's size from the U-Net's middle block"),
    ("lerobot.policies.diffusion.modeling_diffusion", "DiffusionConditionalResidualBlock1d.__init__:cond_encoder",
     "the diffusion sampler reads the global conditioning's size from the block's condition encoder"),
    ("lerobot.processor.normalize_processor", "NormalizerProcessorStep._normalize_action",
     "critic training normalizes the dataset's actions with the base's own statistics"),
    ("lerobot.processor.normalize_processor", "NormalizerProcessorStep.__dataclass_fields__:_tensor_stats",
     "critic training finds the device of the normalizer's statistics"),
    ("lerobot.envs.utils", "_LazyAsyncVectorEnv",
     "libero_elegant builds async vector envs lazily, as LeRobot's own LIBERO env does"),
)


class LeRobotInternalsChanged(RuntimeError):
    """The installed LeRobot lacks an internal the plugin relies on."""


def _resolve(module_name: str, path: str) -> bool:
    """Whether `path` exists in `module_name`. `A.b` is an attribute; `A.f:name` means the source of `A.f`
    mentions `name` (an attribute set in a constructor, or a dataclass field listed in `__dataclass_fields__`)."""
    try:
        target: Any = importlib.import_module(module_name)
    except ImportError:
        return False
    attributes, _, mentioned = path.partition(":")
    for name in attributes.split("."):
        if not hasattr(target, name):
            return False
        target = getattr(target, name)
    if not mentioned:
        return True
    if isinstance(target, dict):
        return mentioned in target
    try:
        return mentioned in inspect.getsource(target)
    except (OSError, TypeError):
        return False


def missing_internals() -> list[str]:
    """The internals the installed LeRobot lacks, each as `module:path (what it is for)`; empty when all exist."""
    return [f"{module}:{path} ({purpose})" for module, path, purpose in INTERNALS if not _resolve(module, path)]


def _changed(what: str) -> LeRobotInternalsChanged:
    return LeRobotInternalsChanged(
        f"the installed lerobot {version('lerobot')} has no {what}, which lerobot-jiti uses (read from lerobot "
        f"{TESTED_LEROBOT}.x); install lerobot=={TESTED_LEROBOT}.* or a lerobot-jiti release made for this lerobot"
    )


def smolvla_prepare_batch(policy: Any, batch: dict[str, Any]) -> dict[str, Any]:
    """SmolVLA's own batch preparation (`SmolVLAPolicy._prepare_batch`: pi-aloha state mapping, padding)."""
    if not hasattr(policy, "_prepare_batch"):
        raise _changed("SmolVLAPolicy._prepare_batch")
    return policy._prepare_batch(batch)


def smolvla_encode_pi_aloha_actions(policy: Any, actions: Tensor) -> Tensor:
    """SmolVLA's mapping of decoded chunks to pi-aloha actions (`adapt_to_pi_aloha` bases)."""
    if not hasattr(policy, "_pi_aloha_encode_actions"):
        raise _changed("SmolVLAPolicy._pi_aloha_encode_actions")
    return policy._pi_aloha_encode_actions(actions)


def diffusion_global_conditioning(policy: Any, batch: dict[str, Any]) -> Tensor:
    """(B, C) the U-Net's global conditioning of an observation-history batch (images and state over
    `n_obs_steps`), as `DiffusionModel.generate_actions` computes it."""
    model = policy.diffusion
    if not hasattr(model, "_prepare_global_conditioning"):
        raise _changed("DiffusionModel._prepare_global_conditioning")
    return model._prepare_global_conditioning(batch)


def diffusion_global_conditioning_dim(policy: Any) -> int:
    """C, the size of `diffusion_global_conditioning`: the middle block's condition encoder takes the
    diffusion-step embedding and the global conditioning, concatenated."""
    try:
        encoder_inputs = policy.diffusion.unet.mid_modules[0].cond_encoder[-1].in_features
    except (AttributeError, IndexError, TypeError) as err:
        raise _changed("DiffusionConditionalUnet1d.mid_modules[0].cond_encoder") from err
    return int(encoder_inputs - policy.config.diffusion_step_embed_dim)


def normalize_actions(preprocessor: Any, actions: Tensor) -> Tensor:
    """Raw actions (T, D) in the base's normalized action space (its preprocessor's normalizer step), on CPU;
    unchanged when the preprocessor does not normalize."""
    from lerobot.processor.normalize_processor import NormalizerProcessorStep

    for step in preprocessor.steps:
        if isinstance(step, NormalizerProcessorStep):
            if not hasattr(step, "_normalize_action") or not hasattr(step, "_tensor_stats"):
                raise _changed("NormalizerProcessorStep._normalize_action / _tensor_stats")
            stats = [t for per_key in step._tensor_stats.values() for t in per_key.values()]
            device = stats[0].device if stats else actions.device
            return step._normalize_action(actions.to(device), inverse=False).cpu()
    return actions


def lazy_async_vector_env(env_fns: list) -> Any:
    """LeRobot's lazily started `AsyncVectorEnv` (its subprocesses start at the first reset)."""
    from lerobot.envs import utils

    if not hasattr(utils, "_LazyAsyncVectorEnv"):
        raise _changed("lerobot.envs.utils._LazyAsyncVectorEnv")
    return utils._LazyAsyncVectorEnv(env_fns)
