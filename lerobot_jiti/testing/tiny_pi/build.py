"""Build a tiny (or a published-size, random-weight) offline pi0 / pi0.5 and save it as lerobot-train does.

`lerobot-jiti-make-tiny-pi OUT --kind pi05` writes OUT/ with config.json, model.safetensors, the processors and
OUT/tokenizer/ (a byte-level BPE tokenizer); the folder loads with `--policy.path` / `--policy.base_policy_path`.
Normalizer statistics are neutral for every mode (mean 0, std 1, min / q01 -1, max / q99 1), so the checkpoint is
self-consistent whatever normalization the config asks for.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.testing.checkpoints import neutral_stats


KINDS = ("pi05", "pi0")
SIZES = ("tiny", "real")
#: prompts in each kind's format, so the tokenizer's merges cover them
_PI_PROMPTS = (
    "Task: reach the red target, State: 12 127 128 255 0 64 200 31;\nAction: ",
    "Task: pick up the ketchup and place it in the basket, State: 99 100 101 140 141 7 8 9;\nAction: ",
    "reach the red target\n",
)


def write_tokenizer(folder: Path) -> Any:
    """The offline stand-in for the PaliGemma tokenizer (bos / eos / pad like it), saved to `folder`."""
    from lerobot_jiti.testing.tiny_tokenizer import TASK_PROMPTS, train_tiny_tokenizer

    tokenizer = train_tiny_tokenizer(["<pad>", "<eos>", "<bos>"], bos_token="<bos>", eos_token="<eos>",
                                     pad_token="<pad>", corpus=(*TASK_PROMPTS, *_PI_PROMPTS))
    tokenizer.save_pretrained(folder)
    return tokenizer


def make_pi_base(
    output_dir: Path,
    *,
    kind: str = "pi05",
    size: str = "tiny",
    state_dim: int = 8,
    action_dim: int = 7,
    camera_names: tuple[str, ...] = ("image", "image2"),
    image_size: int | None = None,
    chunk_size: int | None = None,
    n_action_steps: int | None = None,
    seed: int = 0,
) -> tuple[Any, Any, Any]:
    """(policy, preprocessor, postprocessor) of a random-weight pi0 / pi0.5, its tokenizer written to
    `output_dir/tokenizer`.

    ``size="tiny"``: the `pi05_tiny` / `pi0_tiny` types (~0.2 M parameters). ``size="real"``: LeRobot's own `pi05` /
    `pi0` type at the published sizes (~3.5 B parameters, ~14 GB in fp32; for benchmarks of real-size cost), 224 px
    images and LeRobot's default chunk of 50 unless given; its tokenizer is the small offline one (a subset of the
    real vocabulary's rows is used, which costs the same).
    """
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature

    if kind not in KINDS or size not in SIZES:
        raise ValueError(f"kind must be one of {KINDS} and size one of {SIZES}, got {kind!r}, {size!r}")
    output_dir = Path(output_dir)
    tokenizer_dir = (output_dir / "tokenizer").resolve()
    tokenizer = write_tokenizer(tokenizer_dir)
    overrides: dict[str, Any] = {}
    if size == "tiny":
        from lerobot_jiti.testing.tiny_pi.configuration_tiny_pi import TinyPaliGemmaSizes, TinyPI0Config, TinyPI05Config
        from lerobot_jiti.testing.tiny_pi.modeling_tiny_pi import TinyPI0Policy, TinyPI05Policy
        from lerobot_jiti.testing.tiny_pi.processor_tiny_pi import (
            make_pi0_tiny_pre_post_processors,
            make_pi05_tiny_pre_post_processors,
        )

        config_cls, policy_cls, factory = {
            "pi05": (TinyPI05Config, TinyPI05Policy, make_pi05_tiny_pre_post_processors),
            "pi0": (TinyPI0Config, TinyPI0Policy, make_pi0_tiny_pre_post_processors),
        }[kind]
        overrides = dict(sizes=TinyPaliGemmaSizes(vocab_size=len(tokenizer)), tokenizer_path=str(tokenizer_dir))
    else:
        from lerobot.policies.pi0 import PI0Config, PI0Policy, make_pi0_pre_post_processors
        from lerobot.policies.pi05 import PI05Config, PI05Policy, make_pi05_pre_post_processors

        config_cls, policy_cls, real_factory = {
            "pi05": (PI05Config, PI05Policy, make_pi05_pre_post_processors),
            "pi0": (PI0Config, PI0Policy, make_pi0_pre_post_processors),
        }[kind]

        from lerobot_jiti.testing.tiny_pi.processor_tiny_pi import processors_with_local_tokenizer

        def factory(config: Any, dataset_stats: Any) -> tuple[Any, Any]:
            return processors_with_local_tokenizer(real_factory, config, dataset_stats, str(tokenizer_dir))

    defaults = config_cls(device="cpu")
    image_size = image_size or defaults.image_resolution[0]
    input_features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))}
    for name in camera_names:
        input_features[f"observation.images.{name}"] = PolicyFeature(
            type=FeatureType.VISUAL, shape=(3, image_size, image_size)
        )
    config = config_cls(
        input_features=input_features,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))},
        chunk_size=chunk_size or defaults.chunk_size,
        n_action_steps=n_action_steps or chunk_size or defaults.n_action_steps,
        image_resolution=(image_size, image_size),
        device="cpu",
        push_to_hub=False,
        **overrides,
    )
    torch.manual_seed(seed)
    policy = policy_cls(config).eval()
    preprocessor, postprocessor = factory(config, dataset_stats=neutral_stats(state_dim, action_dim))
    return policy, preprocessor, postprocessor


def build_tiny_pi(output_dir: Path, **kwargs: Any) -> Path:
    """Write a random-weight pi0 / pi0.5 checkpoint (see `make_pi_base` for the arguments) to `output_dir`."""
    from lerobot_jiti.testing.checkpoints import save_like_lerobot_train

    policy, preprocessor, postprocessor = make_pi_base(Path(output_dir), **kwargs)
    return save_like_lerobot_train(policy, preprocessor, postprocessor, Path(output_dir), policy.config.type)


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-make-tiny-pi",
        description="Write a random-weight pi0.5 or pi0 checkpoint that works fully offline (LeRobot's own classes; "
        "tiny by default), for tests, benchmarks and trying lerobot-jiti without downloading a VLA.",
    )
    parser.add_argument("output_dir", type=Path, help="folder to write the checkpoint into")
    parser.add_argument("--kind", choices=KINDS, default="pi05", help="pi05 (state in the prompt) or pi0 (default pi05)")
    parser.add_argument("--size", choices=SIZES, default="tiny",
                        help="tiny (~0.2 M parameters, seconds on a CPU) or real (the published sizes, ~14 GB)")
    parser.add_argument("--state_dim", type=int, default=8, help="size of observation.state (default 8)")
    parser.add_argument("--action_dim", type=int, default=7, help="size of the action (default 7)")
    parser.add_argument("--cameras", default="image,image2",
                        help="comma-separated camera names, each becomes observation.images.<name> (default image,image2)")
    parser.add_argument("--image_size", type=int, default=None,
                        help="square image side in pixels (default: 64 tiny, 224 real)")
    parser.add_argument("--chunk_size", type=int, default=None, help="action chunk length (default: 10 tiny, 50 real)")
    parser.add_argument("--n_action_steps", type=int, default=None, help="actions executed per chunk (default: the chunk)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random weights")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    build_tiny_pi(args.output_dir, kind=args.kind, size=args.size, state_dim=args.state_dim,
                  action_dim=args.action_dim, camera_names=tuple(n for n in args.cameras.split(",") if n),
                  image_size=args.image_size, chunk_size=args.chunk_size, n_action_steps=args.n_action_steps,
                  seed=args.seed)
    print(args.output_dir)


if __name__ == "__main__":
    main()
