"""Every use of LeRobot's private API, in one place.

The plugin wraps LeRobot's policies without retraining or forking them, and a few things it needs are not public
in LeRobot 0.6: SmolVLA's batch preparation and pi-aloha action encoding (the shared-prefix sampler re-runs
SmolVLA's own steps), the diffusion model's global conditioning (encoded once, denoised N times) and its size, the
normalizer's action normalization (the critic's action box), LeRobot's lazy async vector env, pi0 / pi0.5's image
preparation and eager-attention switch (their shared-prefix sampler re-runs `sample_actions`' prefix pass), and the
size constants of their PaliGemma build and tokenizer loading (the offline tiny pi0 / pi0.5 of the tests), GR00T
N1.7's input filter, executed and predicted horizons, feature encoding and the initial noise of its denoising loop
(its shared-backbone sampler runs the backbone once and LeRobot's own loop on N noises), and the VLM folder its
preprocessor loads (the offline tiny GR00T). Each is reached only through a function here; `missing_internals()`
checks all of them against the installed LeRobot, and tests/test_lerobot_compat.py fails loudly, naming what
changed, when a LeRobot release moves one.
"""

from __future__ import annotations

import importlib
import inspect
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.metadata import version
from typing import Any

import torch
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
    ("lerobot.policies.groot.modeling_groot", "GrootPolicy._filter_groot_inputs",
     "the GR00T sampler passes the model the inputs predict_action_chunk passes it"),
    ("lerobot.policies.groot.modeling_groot", "GrootPolicy.__init__:_groot_model",
     "the GR00T sampler runs the policy's GR00T N1.7 model in two parts"),
    ("lerobot.policies.groot.modeling_groot", "GrootPolicy.__init__:_action_queue_steps",
     "the GR00T sampler executes as many rows of a chunk as select_action queues"),
    ("lerobot.policies.groot.modeling_groot", "GrootPolicy._resolve_prediction_horizon",
     "the GR00T sampler cuts chunks to the horizon predict_action_chunk returns"),
    ("lerobot.policies.groot.groot_n1_7", "GR00TN17ActionHead._encode_features",
     "the GR00T sampler encodes the backbone tokens and the state once per decision"),
    ("lerobot.policies.groot.groot_n1_7", "GR00TN17ActionHead.get_action_with_features",
     "the GR00T sampler hands LeRobot's denoising loop its initial noise (its one draw is checked at every call)"),
    ("lerobot.policies.groot.processor_groot", "GrootN17VLMEncodeStep.__dataclass_fields__:model_name",
     "the tiny GR00T's processor names its local Qwen3-VL folder (LeRobot's names nvidia/Cosmos-Reason2-2B)"),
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
    """Raw actions (T, D) in the base's normalized action space, on CPU: through its preprocessor's normalizer step,
    or GR00T N1.7's packing step (which normalizes actions itself); unchanged when the preprocessor does neither."""
    from lerobot.processor.normalize_processor import NormalizerProcessorStep

    for step in preprocessor.steps:
        if isinstance(step, NormalizerProcessorStep):
            if not hasattr(step, "_normalize_action") or not hasattr(step, "_tensor_stats"):
                raise _changed("NormalizerProcessorStep._normalize_action / _tensor_stats")
            stats = [t for per_key in step._tensor_stats.values() for t in per_key.values()]
            device = stats[0].device if stats else actions.device
            return step._normalize_action(actions.to(device), inverse=False).cpu()
        if is_groot_packing_step(step):
            return _groot_normalize_actions(step, actions)
    return actions


def is_groot_packing_step(step: Any) -> bool:
    """Whether `step` is GR00T N1.7's `GrootN17PackInputsStep`, which packs each camera's frames into one video
    clip and normalizes state and actions itself (checked by name: LeRobot's groot module is an optional extra)."""
    return type(step).__name__ == "GrootN17PackInputsStep" and type(step).__module__.startswith("lerobot.policies.groot")


def _groot_normalize_actions(step: Any, actions: Tensor, rows: int = 4096) -> Tensor:
    """(T, D) actions through the packing step's own normalization (one-step chunks, no observation), cut back from
    its padded (T, H_model, D_model) layout."""
    from lerobot.processor import TransitionKey
    from lerobot.processor.converters import create_transition

    normalized = []
    for part in actions.float().split(rows):
        packed = step(create_transition(observation={}, action=part.unsqueeze(1), complementary_data={}))
        normalized.append(packed[TransitionKey.ACTION][:, 0, : actions.shape[1]].cpu())
    return torch.cat(normalized) if normalized else actions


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


def groot_inputs(policy: Any, batch: dict[str, Any]) -> dict[str, Any]:
    """The entries of a preprocessed batch GR00T's model reads at inference (`GrootPolicy._filter_groot_inputs`,
    as `predict_action_chunk` calls it: no action)."""
    if not hasattr(policy, "_filter_groot_inputs"):
        raise _changed("GrootPolicy._filter_groot_inputs")
    return policy._filter_groot_inputs(batch, include_action=False)


def groot_model(policy: Any) -> Any:
    """The GR00T N1.7 model (`GR00TN17`: backbone and action head) a `GrootPolicy` wraps (`_groot_model`)."""
    if not hasattr(policy, "_groot_model"):
        raise _changed("GrootPolicy._groot_model")
    return policy._groot_model


def groot_executed_steps(policy: Any) -> int:
    """The rows of each chunk `GrootPolicy.select_action` queues (`_action_queue_steps`: n_action_steps, capped by
    the checkpoint's action and execution horizons)."""
    if not hasattr(policy, "_action_queue_steps"):
        raise _changed("GrootPolicy._action_queue_steps")
    return int(policy._action_queue_steps)


def groot_prediction_horizon(policy: Any, actions: Tensor) -> int:
    """The rows of the model's (B, H_model, D_model) actions `GrootPolicy.predict_action_chunk` returns."""
    if not hasattr(policy, "_resolve_prediction_horizon"):
        raise _changed("GrootPolicy._resolve_prediction_horizon")
    return int(policy._resolve_prediction_horizon(actions))


def groot_encode_features(action_head: Any, backbone_output: Any, action_input: Any) -> Any:
    """The action head's encoding of one observation (`_encode_features`): the backbone tokens through its VL
    LayerNorm and self-attention (B, L, E), and the state embedding (B, 1, E'), as `get_action` computes them."""
    if not hasattr(action_head, "_encode_features"):
        raise _changed("GR00TN17ActionHead._encode_features")
    return action_head._encode_features(backbone_output, action_input)


class _TorchWithInitialNoise:
    """Stands in for the `torch` module inside LeRobot's GR00T N1.7 module during one call: `randn` of `noise`'s
    shape returns `noise` (in the dtype and on the device asked for), every other name is torch's own. `answered`
    counts the draws it replaced."""

    def __init__(self, noise: Tensor):
        self.noise = noise
        self.answered = 0

    def randn(self, *args: Any, **kwargs: Any) -> Tensor:
        size = kwargs.get("size", args[0] if len(args) == 1 else args)
        if tuple(size) != tuple(self.noise.shape):
            return torch.randn(*args, **kwargs)
        self.answered += 1
        return self.noise.to(dtype=kwargs.get("dtype") or self.noise.dtype,
                             device=kwargs.get("device") or self.noise.device)

    def __getattr__(self, name: str) -> Any:
        return getattr(torch, name)


#: one GR00T call at a time sees the stand-in (it replaces a module global)
_GROOT_NOISE_LOCK = threading.Lock()


def groot_actions_from_noise(action_head: Any, noise: Tensor, **features: Any) -> Tensor:
    """(B, H_model, D_model) actions of GR00T N1.7's own denoising loop (`get_action_with_features`) started
    from `noise` (B, H_model, D_model) instead of the loop's internal `torch.randn` draw.

    LeRobot draws the initial noise inside the loop (`torch.randn`, from the global generator) and takes none. For
    the call, the `torch` global of the loop's module is a stand-in whose `randn` answers that one draw with
    `noise`; the loop, its timesteps and its DiT calls stay LeRobot's code, at no cost per operation (a torch
    function mode would add ~6 us to each of the loop's thousands of torch calls). Refused
    (LeRobotInternalsChanged) if the module no longer uses `torch` so, or the loop draws other than exactly once.
    """
    if not hasattr(action_head, "get_action_with_features"):
        raise _changed("GR00TN17ActionHead.get_action_with_features")
    from lerobot.policies.groot import groot_n1_7 as module

    stand_in = _TorchWithInitialNoise(noise)
    with _GROOT_NOISE_LOCK:
        if getattr(module, "torch", None) is not torch:
            raise _changed(f"`torch` module global of {module.__name__} (the GR00T denoising loop's noise draw)")
        module.torch = stand_in
        try:
            output = action_head.get_action_with_features(**features)
        finally:
            module.torch = torch
    if stand_in.answered != 1:
        raise _changed(f"single torch.randn draw of the initial noise in get_action_with_features "
                       f"(it made {stand_in.answered} draws of shape {tuple(noise.shape)})")
    return output["action_pred"]


def groot_vlm_processor_from(preprocessor: Any, backbone_folder: Any) -> None:
    """Make the GR00T preprocessor's VLM step (`GrootN17VLMEncodeStep.model_name`) load its Qwen3-VL tokenizer and
    image / video processors from `backbone_folder`; LeRobot's factory names nvidia/Cosmos-Reason2-2B, which an
    offline machine cannot fetch. The saved preprocessor then names the folder too."""
    from lerobot.policies.groot.processor_groot import GrootN17VLMEncodeStep

    steps = [step for step in preprocessor.steps if isinstance(step, GrootN17VLMEncodeStep)]
    if len(steps) != 1 or "model_name" not in GrootN17VLMEncodeStep.__dataclass_fields__:
        raise _changed("GrootN17VLMEncodeStep.model_name (one such step in the GR00T preprocessor)")
    steps[0].model_name = str(backbone_folder)
