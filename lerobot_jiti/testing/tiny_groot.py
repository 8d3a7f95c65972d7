"""Build a tiny, random-weight, fully offline GR00T N1.7 (LeRobot's `groot`) and save it as lerobot-train does.

`lerobot-jiti-make-tiny-groot OUT` writes three things:

- `OUT/qwen3_vl/`: a Qwen3-VL backbone folder like nvidia/Cosmos-Reason2-2B's (config, tokenizer with its chat
  template and vision tokens, image and video processors), 64 wide, 2 layers, a 1-block 32-wide vision tower;
- `OUT/gr00t_n1_7/`: a raw GR00T N1.7 checkpoint like nvidia/GR00T-N1.7-3B's (`config.json` of model type
  Gr00tN1d7 naming that backbone folder, `model.safetensors`, and the `processor_config.json` sidecar with the
  image sizes; no `statistics.json`, so the processors normalize with the dataset's statistics, as for a new
  embodiment), a 2-layer 32-wide DiT;
- `OUT/` itself: the LeRobot `groot` policy over that checkpoint (`base_model_path`), its weights and the
  processors of LeRobot's `make_groot_pre_post_processors`, whose VLM step names the local backbone folder.

Everything is LeRobot's and transformers' own classes; only the sizes are small (~0.5 M parameters). Normalizer
statistics are neutral (min -1, max 1 and the rest to match). Paths inside are absolute, so the folders stay put.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.testing.checkpoints import neutral_stats, save_like_lerobot_train

#: the special tokens of the Qwen3-VL tokenizer that its processor and chat template use
_QWEN_SPECIAL_TOKENS = ("<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>",
                        "<|image_pad|>", "<|video_pad|>")
#: Qwen's chat template, cut to what GR00T's VLM step sends (one user turn of images and text)
_CHAT_TEMPLATE = (
    "{% for message in messages %}<|im_start|>{{ message['role'] }}\n"
    "{% if message['content'] is string %}{{ message['content'] }}{% else %}{% for content in message['content'] %}"
    "{% if content['type'] == 'image' %}<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif content['type'] == 'text' %}{{ content['text'] }}{% endif %}{% endfor %}{% endif %}<|im_end|>\n"
    "{% endfor %}{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)
#: Qwen3-VL's patching (16 px patches merged 2 x 2, frames paired in time), as in Cosmos-Reason2-2B
_PATCHING = {"patch_size": 16, "merge_size": 2, "temporal_patch_size": 2}
#: the padded state / action width of the tiny action head (N1.7: 132)
MAX_DIM = 16


def write_tiny_qwen3_vl(folder: Path) -> Path:
    """A tiny random Qwen3-VL backbone folder (config, tokenizer, image and video processors) at `folder`."""
    from transformers import Qwen2VLImageProcessor, Qwen3VLConfig
    from transformers.models.qwen3_vl.video_processing_qwen3_vl import Qwen3VLVideoProcessor

    from lerobot_jiti.testing.tiny_tokenizer import train_tiny_tokenizer

    tokenizer = train_tiny_tokenizer(
        list(_QWEN_SPECIAL_TOKENS), bos_token="<|im_start|>", eos_token="<|im_end|>", pad_token="<|endoftext|>",
        extra_special_tokens={"image_token": "<|image_pad|>", "video_token": "<|video_pad|>",
                              "vision_start_token": "<|vision_start|>", "vision_end_token": "<|vision_end|>"},
    )
    tokenizer.chat_template = _CHAT_TEMPLATE
    tokenizer.save_pretrained(folder)
    token_id = tokenizer.convert_tokens_to_ids
    Qwen3VLConfig(
        image_token_id=token_id("<|image_pad|>"), video_token_id=token_id("<|video_pad|>"),
        vision_start_token_id=token_id("<|vision_start|>"), vision_end_token_id=token_id("<|vision_end|>"),
        tie_word_embeddings=True,
        text_config={
            "hidden_size": 64, "intermediate_size": 128, "num_hidden_layers": 2, "num_attention_heads": 4,
            "num_key_value_heads": 2, "head_dim": 16, "vocab_size": len(tokenizer), "tie_word_embeddings": True,
            "bos_token_id": token_id("<|im_start|>"), "eos_token_id": token_id("<|im_end|>"),
            "max_position_embeddings": 4096,
            # multimodal RoPE over (time, height, width): the sections sum to head_dim / 2
            "rope_scaling": {"mrope_interleaved": True, "mrope_section": [4, 2, 2], "rope_type": "default"},
        },
        vision_config={
            "depth": 1, "hidden_size": 32, "intermediate_size": 64, "num_heads": 2, "out_hidden_size": 64,
            "deepstack_visual_indexes": [0], "num_position_embeddings": 256, "patch_size": _PATCHING["patch_size"],
            "spatial_merge_size": _PATCHING["merge_size"], "temporal_patch_size": _PATCHING["temporal_patch_size"],
        },
    ).save_pretrained(folder)
    Qwen2VLImageProcessor(**_PATCHING).save_pretrained(folder)
    Qwen3VLVideoProcessor(**_PATCHING).save_pretrained(folder)
    return folder


def write_tiny_gr00t_checkpoint(folder: Path, backbone_folder: Path, *, action_horizon: int, image_size: int,
                                seed: int = 0) -> Path:
    """A raw GR00T N1.7 checkpoint of random weights over the backbone at `backbone_folder`."""
    import torch
    from lerobot.policies.groot.groot_n1_7 import GR00TN17, CategorySpecificLinear, GR00TN17Config

    config = GR00TN17Config(
        model_name=str(backbone_folder), backbone_model_type="qwen", model_version="n1.7",
        model_dtype="float32", dtype="float32",
        backbone_embedding_dim=64, select_layer=2,  # the backbone's width and all its layers
        hidden_size=32, input_embedding_dim=32,  # the DiT's width = its heads x head size
        max_state_dim=MAX_DIM, max_action_dim=MAX_DIM, action_horizon=action_horizon, max_seq_len=64,
        diffusion_model_cfg={"positional_embeddings": None, "num_layers": 2, "num_attention_heads": 2,
                             "attention_head_dim": 16, "norm_type": "ada_norm", "dropout": 0.0,
                             "final_dropout": True, "output_dim": 32, "interleave_self_attention": True},
        vl_self_attention_cfg={"positional_embeddings": None, "num_layers": 1, "num_attention_heads": 2,
                               "attention_head_dim": 32, "dropout": 0.0, "final_dropout": True},
    )
    torch.manual_seed(seed)
    model = GR00TN17(config, load_backbone_weights=False)
    # GR00T draws its per-embodiment projections at std 0.02, which a trained checkpoint outgrows; at 32 wide that
    # leaves a random model's velocity near 1e-3, its chunks all but its noise. Unit-gain weights make them
    # depend on what the model observes, which is what the tests check.
    for module in model.action_head.modules():
        if isinstance(module, CategorySpecificLinear):
            torch.nn.init.normal_(module.W, std=module.W.shape[1] ** -0.5)
    model.save_pretrained(folder)
    # Isaac-GR00T's processor sidecar: the image geometry (a 64 px frame makes 4 backbone tokens)
    crop = image_size - image_size // 8
    (folder / "processor_config.json").write_text(json.dumps(
        {"processor_kwargs": {"image_target_size": [image_size, image_size], "image_crop_size": [crop, crop]}},
        indent=2))
    return folder


def make_tiny_groot(
    output_dir: Path,
    *,
    state_dim: int = 8,
    action_dim: int = 7,
    camera_names: tuple[str, ...] = ("image", "image2"),
    image_size: int = 64,
    chunk_size: int = 10,
    n_action_steps: int | None = None,
    seed: int = 0,
) -> tuple[Any, Any, Any]:
    """(policy, preprocessor, postprocessor) of a tiny GR00T N1.7, its backbone and raw checkpoint written under
    `output_dir` (see the module docstring)."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.groot import GrootConfig, GrootPolicy
    from lerobot.policies.groot.processor_groot import make_groot_pre_post_processors

    from lerobot_jiti.lerobot_compat import groot_vlm_processor_from

    if max(state_dim, action_dim) > MAX_DIM:
        raise ValueError(f"the tiny GR00T pads states and actions to {MAX_DIM}; got state {state_dim}, action {action_dim}")
    output_dir = Path(output_dir).resolve()
    backbone = write_tiny_qwen3_vl(output_dir / "qwen3_vl")
    raw = write_tiny_gr00t_checkpoint(output_dir / "gr00t_n1_7", backbone, action_horizon=chunk_size,
                                      image_size=image_size, seed=seed)
    input_features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))}
    for name in camera_names:
        input_features[f"observation.images.{name}"] = PolicyFeature(
            type=FeatureType.VISUAL, shape=(3, image_size, image_size))
    config = GrootConfig(
        base_model_path=str(raw),
        input_features=input_features,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))},
        max_state_dim=MAX_DIM, max_action_dim=MAX_DIM, chunk_size=chunk_size,
        n_action_steps=n_action_steps or chunk_size,
        use_bf16=False,  # fp32 end to end on a CPU; the published recipe's bf16 autocast is the config's default
        device="cpu", push_to_hub=False,
    )
    policy = GrootPolicy(config).eval()
    preprocessor, postprocessor = make_groot_pre_post_processors(
        config, dataset_stats=neutral_stats(state_dim, action_dim))
    groot_vlm_processor_from(preprocessor, backbone)
    return policy, preprocessor, postprocessor


def build_tiny_groot(output_dir: Path, **kwargs: Any) -> Path:
    """Write the tiny GR00T N1.7 checkpoint (see `make_tiny_groot` for the arguments) to `output_dir`."""
    policy, preprocessor, postprocessor = make_tiny_groot(Path(output_dir), **kwargs)
    return save_like_lerobot_train(policy, preprocessor, postprocessor, Path(output_dir), "tiny GR00T N1.7")


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-make-tiny-groot",
        description="Write a tiny random-weight GR00T N1.7 checkpoint (LeRobot's `groot` policy over a tiny "
        "Qwen3-VL backbone) that works fully offline, for tests and trying lerobot-jiti without downloading a VLA.",
    )
    parser.add_argument("output_dir", type=Path, help="folder to write the checkpoint into")
    parser.add_argument("--state_dim", type=int, default=8, help=f"size of observation.state (default 8, at most {MAX_DIM})")
    parser.add_argument("--action_dim", type=int, default=7, help=f"size of the action (default 7, at most {MAX_DIM})")
    parser.add_argument("--cameras", default="image,image2",
                        help="comma-separated camera names, each becomes observation.images.<name> (default image,image2)")
    parser.add_argument("--image_size", type=int, default=64, help="square image side in pixels (default 64)")
    parser.add_argument("--chunk_size", type=int, default=10, help="action chunk length, the action head's horizon (default 10)")
    parser.add_argument("--n_action_steps", type=int, default=None, help="actions executed per chunk (default: the chunk)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random weights")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    build_tiny_groot(args.output_dir, state_dim=args.state_dim, action_dim=args.action_dim,
                     camera_names=tuple(n for n in args.cameras.split(",") if n), image_size=args.image_size,
                     chunk_size=args.chunk_size, n_action_steps=args.n_action_steps, seed=args.seed)
    print(args.output_dir)


if __name__ == "__main__":
    main()
