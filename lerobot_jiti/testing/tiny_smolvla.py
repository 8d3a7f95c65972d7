"""Build a tiny, fully offline SmolVLA checkpoint (random weights) for tests, benchmarks and the quickstart.

The Hugging Face Hub is not always reachable (CI, air-gapped robots), yet SmolVLA needs a VLM folder
(config, tokenizer, processor) to exist. This module writes a miniature SmolVLM folder (llama text model,
SigLIP-style vision tower, byte-level BPE tokenizer with SmolVLA's named special tokens), then a SmolVLA
policy built on it with ``load_vlm_weights=False``, saved with its pre/post-processors exactly as
``lerobot-train`` would save them. The resulting folder loads with ``--policy.path`` / ``base_policy_path``.

The token count per camera is ``(image_size / patch_size / scale_factor) ** 2``: the defaults give 16;
``--image_size 128 --patch_size 16 --scale_factor 1`` gives the 64 tokens per camera of the benchmark.
"""

from __future__ import annotations

import logging
from pathlib import Path

from lerobot_jiti.cli_parser import FlagParser


SPECIAL_TOKENS = {
    "fake_image_token": "<fake_token_around_image>",
    "global_image_token": "<global-img>",
    "image_token": "<image>",
}


def build_tiny_smolvlm(
    output_dir: Path,
    *,
    hidden_size: int = 64,
    num_layers: int = 4,
    vision_hidden_size: int = 32,
    vision_layers: int = 2,
    image_size: int = 64,
    patch_size: int = 16,
    scale_factor: int = 2,
    num_heads: int | None = None,
    num_kv_heads: int | None = None,
    intermediate_size: int | None = None,
    vision_heads: int | None = None,
    vision_intermediate_size: int | None = None,
) -> Path:
    """Write a SmolVLM folder (config, tokenizer, processor) usable as `vlm_model_name`; miniature by default.

    Unset head counts and intermediate sizes follow the miniature rule (16-wide heads, 2x MLP)."""
    from transformers import SmolVLMConfig
    from transformers.models.smolvlm import SmolVLMImageProcessor, SmolVLMProcessor, SmolVLMVideoProcessor

    from lerobot_jiti.testing.tiny_tokenizer import train_tiny_tokenizer

    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    tokenizer = train_tiny_tokenizer(
        ["<|endoftext|>", "<pad>", *SPECIAL_TOKENS.values(), "<end_of_utterance>"],
        bos_token="<|endoftext|>",
        eos_token="<|endoftext|>",
        pad_token="<pad>",
        extra_special_tokens=SPECIAL_TOKENS,
    )
    vocab_size = len(tokenizer)

    num_heads = num_heads or max(1, hidden_size // 16)
    config = SmolVLMConfig(
        text_config={
            "model_type": "llama",
            "hidden_size": hidden_size,
            "intermediate_size": intermediate_size or hidden_size * 2,
            "num_hidden_layers": num_layers,
            "num_attention_heads": num_heads,
            "num_key_value_heads": num_kv_heads or num_heads,
            "head_dim": hidden_size // num_heads,
            "vocab_size": vocab_size,
            "max_position_embeddings": 2048,
            "pad_token_id": tokenizer.pad_token_id,
        },
        vision_config={
            "hidden_size": vision_hidden_size,
            "intermediate_size": vision_intermediate_size or vision_hidden_size * 2,
            "num_hidden_layers": vision_layers,
            "num_attention_heads": vision_heads or max(1, vision_hidden_size // 16),
            "image_size": image_size,
            "patch_size": patch_size,
        },
        scale_factor=scale_factor,
        image_token_id=tokenizer.convert_tokens_to_ids(SPECIAL_TOKENS["image_token"]),
        vocab_size=vocab_size,
    )
    config.save_pretrained(output_dir)
    image_processor = SmolVLMImageProcessor(
        do_resize=False, do_image_splitting=False, max_image_size={"longest_edge": image_size}
    )
    image_seq_len = (image_size // patch_size // scale_factor) ** 2
    processor = SmolVLMProcessor(
        image_processor=image_processor,
        tokenizer=tokenizer,
        video_processor=SmolVLMVideoProcessor(),
        image_seq_len=image_seq_len,
    )
    processor.save_pretrained(output_dir)
    return output_dir


def build_tiny_smolvla(
    output_dir: Path,
    *,
    state_dim: int = 8,
    action_dim: int = 7,
    camera_names: tuple[str, ...] = ("image", "image2"),
    image_size: int = 64,
    patch_size: int = 16,
    scale_factor: int = 2,
    chunk_size: int = 10,
    n_action_steps: int = 10,
    num_steps: int = 10,
    seed: int = 0,
    vlm_size: str = "tiny",
) -> Path:
    """Write a tiny random-weight SmolVLA checkpoint (config, weights, processors) to `output_dir`.

    The policy takes ``observation.state`` (state_dim), one RGB camera per name in ``camera_names``
    (``observation.images.<name>``, image_size x image_size) and a task string; it outputs ``action``
    (action_dim). Normalizer statistics are unit (mean 0, std 1) so the checkpoint is self-consistent.

    ``vlm_size="smolvla"`` builds the real SmolVLA's dimensions instead (random weights, ~450 M parameters):
    SmolVLM2-500M's text model (hidden 960, 16 layers after SmolVLA's layer cut, 15 heads, 5 KV heads) and
    SigLIP vision tower (hidden 768, 12 layers) at 512 px, patch 16, pixel shuffle 4 (64 tokens per camera);
    ``image_size``, ``patch_size`` and ``scale_factor`` are then ignored. For benchmarks of real-size cost.
    """
    import torch  # here, not at the top: `--help` does not wait for torch
    from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
    from lerobot.policies.smolvla.configuration_smolvla import SmolVLAConfig
    from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy
    from lerobot.policies.smolvla.processor_smolvla import make_smolvla_pre_post_processors

    from lerobot_jiti.testing.checkpoints import save_like_lerobot_train

    output_dir = Path(output_dir)
    if vlm_size == "smolvla":
        image_size, patch_size, scale_factor = 512, 16, 4
        vlm_dims = dict(
            hidden_size=960, num_layers=16, num_heads=15, num_kv_heads=5, intermediate_size=2560,
            vision_hidden_size=768, vision_layers=12, vision_heads=12, vision_intermediate_size=3072,
        )
    elif vlm_size == "tiny":
        vlm_dims = {}
    else:
        raise ValueError(f"vlm_size must be 'tiny' or 'smolvla', got {vlm_size!r}")
    vlm_dir = build_tiny_smolvlm(
        output_dir / "tiny_smolvlm",
        image_size=image_size,
        patch_size=patch_size,
        scale_factor=scale_factor,
        **vlm_dims,
    )
    input_features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))}
    for name in camera_names:
        input_features[f"observation.images.{name}"] = PolicyFeature(
            type=FeatureType.VISUAL, shape=(3, image_size, image_size)
        )
    output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    config = SmolVLAConfig(
        vlm_model_name=str(vlm_dir.resolve()),
        load_vlm_weights=False,
        input_features=input_features,
        output_features=output_features,
        chunk_size=chunk_size,
        n_action_steps=n_action_steps,
        num_steps=num_steps,
        resize_imgs_with_padding=(image_size, image_size),
        tokenizer_max_length=16,
        normalization_mapping={
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        },
        device="cpu",
        push_to_hub=False,
    )
    torch.manual_seed(seed)
    policy = SmolVLAPolicy(config)
    stats = {
        "observation.state": {"mean": torch.zeros(state_dim), "std": torch.ones(state_dim)},
        "action": {"mean": torch.zeros(action_dim), "std": torch.ones(action_dim)},
    }
    preprocessor, postprocessor = make_smolvla_pre_post_processors(config, dataset_stats=stats)
    return save_like_lerobot_train(policy, preprocessor, postprocessor, output_dir, "Tiny SmolVLA")


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-make-tiny-smolvla",
        description="Write a tiny random-weight SmolVLA checkpoint that works fully offline "
        "(for tests, benchmarks and trying lerobot-jiti without downloading a VLA).",
    )
    parser.add_argument("output_dir", type=Path, help="folder to write the checkpoint into")
    parser.add_argument("--state_dim", type=int, default=8, help="size of observation.state (default 8)")
    parser.add_argument("--action_dim", type=int, default=7, help="size of the action (default 7)")
    parser.add_argument(
        "--cameras",
        default="image,image2",
        help="comma-separated camera names, each becomes observation.images.<name> (default image,image2)",
    )
    parser.add_argument("--image_size", type=int, default=64, help="square image side in pixels")
    parser.add_argument("--patch_size", type=int, default=16, help="vision patch size in pixels")
    parser.add_argument("--scale_factor", type=int, default=2, help="SmolVLM pixel-shuffle factor")
    parser.add_argument("--chunk_size", type=int, default=10, help="action chunk length predicted")
    parser.add_argument("--n_action_steps", type=int, default=10, help="actions executed per chunk")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random weights")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    build_tiny_smolvla(
        args.output_dir,
        state_dim=args.state_dim,
        action_dim=args.action_dim,
        camera_names=tuple(name for name in args.cameras.split(",") if name),
        image_size=args.image_size,
        patch_size=args.patch_size,
        scale_factor=args.scale_factor,
        chunk_size=args.chunk_size,
        n_action_steps=args.n_action_steps,
        seed=args.seed,
    )
    print(args.output_dir)


if __name__ == "__main__":
    main()
