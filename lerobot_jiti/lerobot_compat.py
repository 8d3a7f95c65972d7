"""Every use of LeRobot's private API, in one place.

The plugin wraps LeRobot's policies without retraining or forking them, and a few things it needs are not public
in LeRobot 0.6: SmolVLA's batch preparation and pi-aloha action encoding (the shared-prefix sampler re-runs
SmolVLA's own steps), the diffusion model's global conditioning (encoded once, denoised N times) and its size, the
normalizer's action normalization (the critic's action box), LeRobot's lazy async vector env, pi0 / pi0.5's image
preparation and eager-attention switch (their shared-prefix sampler re-runs `sample_actions`' prefix pass), and the
size constants of their PaliGemma build and tokenizer loading (the offline tiny pi0 / pi0.5 of the tests). Each is reached
only through a function here; `missing_internals()` checks all of them against the installed LeRobot, and
tests/test_lerobot_compat.py fails loudly, naming what changed, when a LeRobot release moves one.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Iterator
from contextlib import contextmanager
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
    *(
        entry
        for module, policy in (("lerobot.policies.pi0.modeling_pi0", "PI0"), ("lerobot.policies.pi05.modeling_pi05", "PI05"))
        for entry in (
            (module, f"{policy}Policy._preprocess_images",
             f"the {policy} shared-prefix sampler prepares images as predict_action_chunk does"),
            (module, f"{policy}Pytorch.sample_actions:_attn_implementation",
             f"the {policy} shared-prefix sampler selects eager attention as sample_actions does"),
            (module, "get_gemma_config", f"the tiny {policy} sizes its PaliGemma and action expert"),
            (module, "GemmaConfig", f"the tiny {policy} states those sizes"),
            (module, "PaliGemmaForConditionalGenerationWithPiGemma",
             f"the tiny {policy} sizes the vocabulary and SigLIP tower LeRobot hard-codes"),
            (module, "PiGemmaForCausalLM", f"the tiny {policy} sizes its action expert's vocabulary"),
        )
    ),
    ("lerobot.processor.tokenizer_processor", "AutoTokenizer",
     "the tiny pi0 / pi0.5 processors are built offline (LeRobot's load google/paligemma-3b-pt-224)"),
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


def pi_preprocess_images(policy: Any, batch: dict[str, Any]) -> tuple[list[Tensor], list[Tensor]]:
    """pi0 / pi0.5's own image preparation (`_preprocess_images`: resize with padding to [-1, 1], empty cameras
    masked), the first step of their `predict_action_chunk`."""
    if not hasattr(policy, "_preprocess_images"):
        raise _changed(f"{type(policy).__name__}._preprocess_images")
    return policy._preprocess_images(batch)


def pi_use_eager_attention(model: Any) -> None:
    """Select eager attention for the PaliGemma prefix pass, as pi0 / pi0.5's `sample_actions` does before it (the
    4-D float masks it builds are meant for it; another kernel would change the numbers)."""
    try:
        model.paligemma_with_expert.paligemma.model.language_model.config._attn_implementation = "eager"
    except AttributeError as err:
        raise _changed("PaliGemmaWithExpertModel.paligemma.model.language_model.config") from err


@contextmanager
def pi_model_sizes(
    modeling_module: Any, gemma_sizes: dict[str, dict[str, int]], vocab_size: int, vision_sizes: dict[str, int]
) -> Iterator[None]:
    """Within the block, LeRobot's pi0 / pi0.5 modeling module builds its PaliGemma and action expert at other sizes.

    LeRobot 0.6 knows two Gemma variants (`get_gemma_config`: gemma_300m, gemma_2b) and sets the 257 152-token
    vocabulary and SigLIP's So400m tower (intermediate 4304, projection 2048) inside `PaliGemmaWithExpertModel`; a
    model of a few thousand parameters per layer needs all of them small. The block replaces, in that one module,
    `get_gemma_config` by a lookup in `gemma_sizes` (variant -> GemmaConfig fields) and the two Hugging Face model
    constructors by ones that first set `vocab_size` and the vision tower's `vision_sizes` on the config LeRobot
    built. Everything else (the layers, masks, prefix / suffix passes) stays LeRobot's code. Restored on exit.
    """
    names = ("get_gemma_config", "GemmaConfig", "PaliGemmaForConditionalGenerationWithPiGemma", "PiGemmaForCausalLM")
    for name in names:
        if not hasattr(modeling_module, name):
            raise _changed(f"{modeling_module.__name__}.{name}")
    saved = {name: getattr(modeling_module, name) for name in names}
    gemma_config_cls = saved["GemmaConfig"]
    build_vlm = saved["PaliGemmaForConditionalGenerationWithPiGemma"]
    build_expert = saved["PiGemmaForCausalLM"]

    def get_gemma_config(variant: str) -> Any:
        if variant not in gemma_sizes:
            raise ValueError(f"no size is given for the Gemma variant {variant!r}; sized: {sorted(gemma_sizes)}")
        return gemma_config_cls(**gemma_sizes[variant])

    def sized_vlm(config: Any) -> Any:
        config.text_config.vocab_size = vocab_size
        config.image_token_index = vocab_size - 1
        for field, value in vision_sizes.items():
            setattr(config.vision_config, field, value)
        return build_vlm(config=config)

    def sized_expert(config: Any) -> Any:
        config.vocab_size = vocab_size
        return build_expert(config=config)

    replacements = {"get_gemma_config": get_gemma_config,
                    "PaliGemmaForConditionalGenerationWithPiGemma": sized_vlm, "PiGemmaForCausalLM": sized_expert}
    try:
        for name, replacement in replacements.items():
            setattr(modeling_module, name, replacement)
        yield
    finally:
        for name, original in saved.items():
            setattr(modeling_module, name, original)


@contextmanager
def hub_tokenizer_from(tokenizer: Any) -> Iterator[None]:
    """Within the block, LeRobot's `TokenizerProcessorStep(tokenizer_name=...)` loads `tokenizer` instead of the
    named Hub tokenizer: pi0 / pi0.5's processor factories name google/paligemma-3b-pt-224, which an offline machine
    cannot fetch. The caller then points the step's `tokenizer_name` at a local copy, so the saved processor loads
    that copy."""
    from lerobot.processor import tokenizer_processor

    if not hasattr(tokenizer_processor, "AutoTokenizer"):
        raise _changed("lerobot.processor.tokenizer_processor.AutoTokenizer")
    original = tokenizer_processor.AutoTokenizer

    class _GivenTokenizer:
        @staticmethod
        def from_pretrained(name: str, *args: Any, **kwargs: Any) -> Any:
            return tokenizer

    tokenizer_processor.AutoTokenizer = _GivenTokenizer
    try:
        yield
    finally:
        tokenizer_processor.AutoTokenizer = original
