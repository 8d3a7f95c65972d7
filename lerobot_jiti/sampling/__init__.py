"""Candidate samplers: a registry keyed by base policy type, one interface returning (B, N, H, D) chunks."""

from __future__ import annotations

from collections.abc import Callable

from lerobot.configs import PreTrainedConfig
from lerobot.policies import PreTrainedPolicy

from lerobot_jiti.sampling.base import CandidateSampler, Encoding


def _make_shared_prefix(base: PreTrainedPolicy) -> CandidateSampler:
    from lerobot_jiti.sampling.flow_matching import SmolVLASharedPrefixSampler

    return SmolVLASharedPrefixSampler(base)


def _make_pi_shared_prefix(base: PreTrainedPolicy) -> CandidateSampler:
    from lerobot_jiti.sampling.flow_matching import PiSharedPrefixSampler

    return PiSharedPrefixSampler(base)


def _make_naive(base: PreTrainedPolicy) -> CandidateSampler:
    from lerobot_jiti.sampling.flow_matching import NaiveReplicationSampler

    return NaiveReplicationSampler(base)


def _make_groot_shared_backbone(base: PreTrainedPolicy) -> CandidateSampler:
    from lerobot_jiti.sampling.groot import GrootSharedBackboneSampler

    return GrootSharedBackboneSampler(base)


def _make_diffusion(base: PreTrainedPolicy) -> CandidateSampler:
    from lerobot_jiti.sampling.diffusion import DiffusionSampler

    return DiffusionSampler(base)


NATIVE_SAMPLERS: dict[str, dict[str, Callable[[PreTrainedPolicy], CandidateSampler]]] = {
    "smolvla": {"shared_prefix": _make_shared_prefix, "naive": _make_naive},
    "pi0": {"shared_prefix": _make_pi_shared_prefix, "naive": _make_naive},
    "pi05": {"shared_prefix": _make_pi_shared_prefix, "naive": _make_naive},
    "groot": {"shared_prefix": _make_groot_shared_backbone},
    "diffusion": {"diffusion": _make_diffusion},
}


def native_type(config: PreTrainedConfig) -> str:
    """The policy type whose samplers fit `config`: its own registered type, or the nearest registered parent's
    (a config subclassing PI05Config, e.g. the tiny `pi05_tiny` or a user's fine-tuning variant, samples as pi05)."""
    for config_class in type(config).__mro__:
        if not issubclass(config_class, PreTrainedConfig):
            continue
        try:
            name = PreTrainedConfig.get_choice_name(config_class)
        except ValueError:  # an unregistered class of the hierarchy (a mixin, PreTrainedConfig itself)
            continue
        if name in NATIVE_SAMPLERS:
            return name
    return config.type


def make_sampler(
    base: PreTrainedPolicy, choice: str, allow_fallback: bool, perturbation_scale: float
) -> CandidateSampler:
    """Build the sampler for `base` (see `JitiConfig.sampler`), refusing combinations that cannot work."""
    from lerobot_jiti.sampling.fallback import PerturbationSampler

    base_type = native_type(base.config)
    native = NATIVE_SAMPLERS.get(base_type, {})
    if choice == "perturbation":
        return PerturbationSampler(base, perturbation_scale)
    if choice == "auto":
        if native:
            return next(iter(native.values()))(base)
        if not allow_fallback:
            raise ValueError(
                f"base policy type {base_type!r} has no candidate sampler (native ones: "
                f"{sorted(NATIVE_SAMPLERS)}) and --policy.allow_fallback_sampler=false. Allow the perturbation "
                "fallback (--policy.allow_fallback_sampler=true) or wrap a stochastic policy."
            )
        return PerturbationSampler(base, perturbation_scale)
    if choice not in native:
        raise ValueError(
            f"--policy.sampler={choice} does not apply to base policy type {base_type!r}; "
            f"available for it: {['auto', *native, 'perturbation']}"
        )
    return native[choice](base)


__all__ = ["CandidateSampler", "Encoding", "NATIVE_SAMPLERS", "make_sampler", "native_type"]
