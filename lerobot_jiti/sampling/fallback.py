"""Fallback sampler for deterministic policies (ACT, VQ-BeT, ...): perturb the base chunk.

ACT decodes with a zero latent at inference, so its chunks do not depend on any noise. Candidate 0 is the
base's own chunk, unchanged (`decode_default`); every other candidate adds `scale * noise` (normalized
action units) to it. It is
a documented approximation, not a sample from the policy, so using it logs a warning once.
"""

from __future__ import annotations

import logging
from typing import Any

from torch import Tensor

from lerobot_jiti.sampling.base import CandidateSampler, Encoding

logger = logging.getLogger(__name__)


def check_perturbation_scale(scale: float) -> None:
    """The rule for the perturbation scale, stated once (the sampler and `JitiConfig.validate_settings` apply it)."""
    if not scale > 0:
        raise ValueError(f"perturbation_scale must be > 0, got {scale}")


class PerturbationSampler(CandidateSampler):
    """Candidates = base chunk + Gaussian perturbation (candidate 0 unperturbed)."""

    name = "perturbation"

    def __init__(self, base, scale: float):
        super().__init__(base)
        check_perturbation_scale(scale)
        self.scale = scale
        logger.warning(
            "Base policy type %r has no stochastic sampler: jiti candidates are the base chunk plus Gaussian "
            "perturbations of std %.3g (normalized action units). Candidate 0 is the base chunk unchanged.",
            base.config.type,
            scale,
        )

    @property
    def noise_shape(self) -> tuple[int, int]:
        return self.n_action_steps, self.action_dim

    def encode(self, batch: dict[str, Any]) -> Encoding:
        chunk = self.base.predict_action_chunk(batch)[:, : self.n_action_steps]
        return Encoding(batch_size=chunk.shape[0], features=None, state={"chunk": chunk})

    def decode_default(self, encoding: Encoding, noise: Tensor) -> Tensor:
        """The base chunk itself, unperturbed (ACT ignores noise)."""
        return encoding.state["chunk"]

    def decode(self, encoding: Encoding, noise: Tensor) -> Tensor:
        """Perturbed copies of the base chunk, one per noise."""
        self._check_noise(encoding, noise)
        chunk = encoding.state["chunk"].unsqueeze(1)  # (B, 1, H, D)
        return chunk + self.scale * noise.to(chunk.device)
