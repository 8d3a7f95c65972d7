"""`lerobot-jiti-wrap`: a jiti checkpoint from a base policy, with or without a trained critic, without training.

    lerobot-jiti-wrap --policy.base_policy_path=lerobot/smolvla_libero --output_dir=ckpt/jiti_off --policy.mode=off
    lerobot-jiti-wrap --policy.critic_path=outputs/train/jiti/checkpoints/last/pretrained_model \
        --policy.embed_base_policy=true --policy.threshold=1.5 --output_dir=ckpt/jiti_shippable

With `--policy.critic_path`, that jiti checkpoint is the starting point: its critic weights and every setting
(architecture, calibrated tau / k, its base) are kept, and the `--policy.*` options given replace settings.
Without it, a new jiti config wraps `--policy.base_policy_path` with an untrained critic (for `mode=off` or
`selection=random` baselines; a warning says that its choices are chance otherwise). The folder is what
lerobot-eval / lerobot-rollout load with `--policy.path` and what `push_to_hub` uploads: config, critic weights,
the base's processors, the model card (README.md) and, with `--policy.embed_base_policy=true`, the base itself.
It is written under a temporary name and renamed when complete; an existing `--output_dir` is refused.
"""

from __future__ import annotations

import difflib
import logging
import shutil
from collections.abc import Sequence
from pathlib import Path

from lerobot_jiti.cli_parser import FlagParser

logger = logging.getLogger(__name__)

PROG = "lerobot-jiti-wrap"
POLICY_PREFIX = "--policy."


class WrapError(ValueError):
    """The wrap was refused before anything was written (the message says what to change)."""


def policy_overrides(extras: Sequence[str]) -> list[str]:
    """`--policy.<field>=<value>` words as the `--<field>=<value>` overrides LeRobot's config parser reads;
    a field JitiConfig does not have is refused with the closest one named."""
    import dataclasses

    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig

    fields = sorted(f.name for f in dataclasses.fields(JitiConfig) if f.init)
    overrides = []
    for word in extras:
        name, sep, value = word.removeprefix(POLICY_PREFIX).partition("=")
        if not word.startswith(POLICY_PREFIX) or not sep:
            raise WrapError(f"unexpected argument {word!r}: give jiti settings as --policy.<field>=<value>")
        if name not in fields:
            close = difflib.get_close_matches(name, fields, n=1, cutoff=0.6)
            hint = f": did you mean --policy.{close[0]}?" if close else " (the fields: lerobot-eval --policy.type=jiti --help)"
            raise WrapError(f"jiti has no setting --policy.{name}{hint}")
        overrides.append(f"--{name}={value}")
    return overrides


def wrap_checkpoint(output_dir: Path, critic_path: str | None, overrides: Sequence[str]) -> Path:
    """Build the jiti policy (loading its base, and the critic of `critic_path` when given) and save it to
    `output_dir`, which must not exist. Returns `output_dir`."""
    import draccus
    from draccus.utils import ParsingError
    from lerobot.configs.policies import PreTrainedConfig

    from lerobot_jiti.policies.jiti.base_loading import EMBEDDED_BASE_DIR, resolve_checkpoint_folder
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    output_dir = Path(output_dir).expanduser().resolve()
    if output_dir.exists():
        raise WrapError(f"--output_dir {output_dir} already exists; choose a new folder (nothing was written)")
    given = dict(override.split("=", 1) for override in overrides)  # --field -> value
    if given.get("--push_to_hub", "").lower() == "true":
        raise WrapError("lerobot-jiti-wrap writes a folder and pushes nothing: upload it afterwards with "
                        "`hf upload <repo_id> <--output_dir>` (its README.md is the model card)")
    if critic_path is None and "--base_policy_path" not in given:
        raise WrapError("give --policy.base_policy_path (the policy to wrap), --policy.critic_path (a trained jiti "
                        "checkpoint, with its base), or both")
    try:
        if critic_path is None:
            config = draccus.parse(config_class=JitiConfig, args=list(overrides))
            policy = JitiPolicy(config)
        else:
            folder = resolve_checkpoint_folder(critic_path, what="critic checkpoint")
            config = PreTrainedConfig.from_pretrained(folder, cli_overrides=list(overrides))
            if not isinstance(config, JitiConfig):
                raise WrapError(f"--policy.critic_path {critic_path} holds a {config.type!r} policy, not a jiti "
                                "checkpoint: pass it as --policy.base_policy_path to wrap it with a new critic")
            if "--base_policy_path" in given and (folder / EMBEDDED_BASE_DIR).is_dir():
                raise WrapError(f"{critic_path} embeds its base ({EMBEDDED_BASE_DIR}/), which its critic was trained on; "
                                "it is always the one loaded, so --policy.base_policy_path would be ignored")
            policy = JitiPolicy.from_pretrained(folder, config=config)
    except ParsingError as err:
        raise WrapError(f"bad --policy value: {err}") from err
    policy.config.pretrained_path = None
    partial = output_dir.with_name(f".{output_dir.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    try:
        policy.save_pretrained(partial)
        partial.rename(output_dir)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    logger.info("jiti checkpoint written to %s (base %s, critic %s)", output_dir, policy.config.base_policy_path,
                critic_path or "untrained")
    return output_dir


def build_parser() -> FlagParser:
    parser = FlagParser(
        prog=PROG,
        description="Write a jiti checkpoint (for lerobot-eval / lerobot-rollout --policy.path, or a Hub push) "
        "from a base policy and optionally a trained critic, without training. Any jiti setting can be given "
        "as --policy.<field>=<value> (the fields: lerobot-eval --policy.type=jiti --help).",
        epilog="e.g. lerobot-jiti-wrap --policy.critic_path=outputs/train/jiti/checkpoints/last/pretrained_model "
        "--policy.embed_base_policy=true --output_dir=ckpt/jiti",
        passthrough_prefix=POLICY_PREFIX,
    )
    parser.add_argument("--output_dir", type=Path, required=True, help="the new checkpoint folder (must not exist)")
    parser.add_argument("--policy.critic_path", dest="critic_path", default=None,
                        help="a trained jiti checkpoint (local folder or Hub id): its critic and settings are kept")
    parser.add_argument("--policy.base_policy_path", dest="base_policy_path", default=None,
                        help="the base policy to wrap (local folder or Hub id); without --policy.critic_path the "
                        "critic is untrained")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)  # --help ends here, before torch is imported
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiSettingsError

    logging.basicConfig(level=logging.INFO)
    try:
        overrides = policy_overrides(extras)
        if args.base_policy_path is not None:
            overrides.insert(0, f"--base_policy_path={args.base_policy_path}")
        output = wrap_checkpoint(args.output_dir, args.critic_path, overrides)
    except (ValueError, FileNotFoundError, JitiSettingsError) as err:  # WrapError, jiti's refusals of a setting
        parser.exit(2, f"{PROG}: error: {err}\n")
    print(output)


if __name__ == "__main__":
    main()
