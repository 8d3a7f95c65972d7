"""Configs of the tiny pi0 / pi0.5 (`--policy.type=pi0_tiny` / `pi05_tiny`): LeRobot's PI0Config / PI05Config
plus the model sizes LeRobot 0.6 does not let a config choose, and a local tokenizer."""

from __future__ import annotations

from dataclasses import dataclass, field
from lerobot.configs import PreTrainedConfig
from lerobot.policies.pi0.configuration_pi0 import PI0Config
from lerobot.policies.pi05.configuration_pi05 import PI05Config

#: the variant names LeRobot's config accepts, and which of the two models each one sizes here
VLM_VARIANT = "gemma_2b"
EXPERT_VARIANT = "gemma_300m"
#: query heads of LeRobot's joint prefix/suffix attention (`compute_layer_complete` reshapes to 8 heads)
NUM_HEADS = 8


@dataclass
class TinyPaliGemmaSizes:
    """The sizes of a tiny PaliGemma + action expert (the published ones in brackets)."""

    # Width of the PaliGemma language model [gemma_2b: 2048].
    vlm_width: int = 64
    # MLP width of the PaliGemma language model [16 384].
    vlm_mlp_dim: int = 128
    # Width of the action expert [gemma_300m: 1024].
    expert_width: int = 32
    # MLP width of the action expert [4096].
    expert_mlp_dim: int = 64
    # Layers of both models; equal, since the expert attends to the VLM layer by layer [18].
    depth: int = 2
    # Width of each of the 8 query heads (one key/value head) [256].
    head_dim: int = 8
    # Vocabulary size; must cover the tokenizer (`tokenizer_path`) [257 152].
    vocab_size: int = 512
    # SigLIP vision tower: width, layers, heads, MLP width, patch size [So400m: 1152, 27, 16, 4304, 14].
    vision_width: int = 32
    vision_depth: int = 1
    vision_heads: int = 2
    vision_mlp_dim: int = 64
    patch_size: int = 16

    def gemma_sizes(self) -> dict[str, dict[str, int]]:
        """GemmaConfig fields per variant name: the VLM for `VLM_VARIANT`, the action expert for `EXPERT_VARIANT`."""
        common = dict(depth=self.depth, num_heads=NUM_HEADS, num_kv_heads=1, head_dim=self.head_dim)
        return {
            VLM_VARIANT: dict(width=self.vlm_width, mlp_dim=self.vlm_mlp_dim, **common),
            EXPERT_VARIANT: dict(width=self.expert_width, mlp_dim=self.expert_mlp_dim, **common),
        }

    def vision_sizes(self) -> dict[str, int]:
        """SigLIP config fields; the projector maps the tower's width to the VLM's."""
        return dict(hidden_size=self.vision_width, num_hidden_layers=self.vision_depth,
                    num_attention_heads=self.vision_heads, intermediate_size=self.vision_mlp_dim,
                    patch_size=self.patch_size, projection_dim=self.vlm_width)


@dataclass
class TinyPiFields:
    """What the tiny pi0 and pi0.5 add to (or change in) LeRobot's configs; listed first among their bases, so its
    defaults win over LeRobot's (the small chunk, state / action padding, images)."""

    # Sizes of the PaliGemma, the action expert and SigLIP (LeRobot's config can only name the published ones).
    sizes: TinyPaliGemmaSizes = field(default_factory=TinyPaliGemmaSizes)
    # Local folder of the tokenizer (written by lerobot-jiti-make-tiny-pi): used instead of
    # google/paligemma-3b-pt-224, which LeRobot's processors fetch from the Hub.
    tokenizer_path: str | None = None
    chunk_size: int = 10
    n_action_steps: int = 10
    max_state_dim: int = 8
    max_action_dim: int = 8
    image_resolution: tuple[int, int] = (64, 64)

    def __post_init__(self) -> None:
        super().__post_init__()  # LeRobot's checks first
        if (self.paligemma_variant, self.action_expert_variant) != (VLM_VARIANT, EXPERT_VARIANT):
            raise ValueError(
                f"{self.type}: `sizes` sizes both models; keep paligemma_variant={VLM_VARIANT} and "
                f"action_expert_variant={EXPERT_VARIANT} (got {self.paligemma_variant}, {self.action_expert_variant})"
            )
        if self.image_resolution[0] % self.sizes.patch_size:
            raise ValueError(f"{self.type}: image_resolution {self.image_resolution} is not a multiple of "
                             f"sizes.patch_size={self.sizes.patch_size}")


@PreTrainedConfig.register_subclass("pi05_tiny")
@dataclass
class TinyPI05Config(TinyPiFields, PI05Config):
    """pi0.5 at tiny sizes; its prompt holds the task and the 8 discretized state values."""

    tokenizer_max_length: int = 64


@PreTrainedConfig.register_subclass("pi0_tiny")
@dataclass
class TinyPI0Config(TinyPiFields, PI0Config):
    """pi0 at tiny sizes; its prompt holds the task alone."""

    tokenizer_max_length: int = 32
