"""The tiny pi0 / pi0.5 policies: LeRobot's PI0Policy / PI05Policy, built at the config's sizes."""

from __future__ import annotations

from lerobot.policies.pi0 import modeling_pi0
from lerobot.policies.pi0.modeling_pi0 import PI0Policy
from lerobot.policies.pi05 import modeling_pi05
from lerobot.policies.pi05.modeling_pi05 import PI05Policy

from lerobot_jiti.lerobot_compat import pi_model_sizes
from lerobot_jiti.testing.tiny_pi.configuration_tiny_pi import TinyPI0Config, TinyPI05Config


class TinyPI05Policy(PI05Policy):
    """LeRobot's pi0.5 at `config.sizes`; loading (`from_pretrained`) builds it the same way."""

    config_class = TinyPI05Config
    name = "pi05_tiny"

    def __init__(self, config: TinyPI05Config, **kwargs) -> None:
        sizes = config.sizes
        with pi_model_sizes(modeling_pi05, sizes.gemma_sizes(), sizes.vocab_size, sizes.vision_sizes()):
            super().__init__(config, **kwargs)


class TinyPI0Policy(PI0Policy):
    """LeRobot's pi0 at `config.sizes`; loading (`from_pretrained`) builds it the same way."""

    config_class = TinyPI0Config
    name = "pi0_tiny"

    def __init__(self, config: TinyPI0Config, **kwargs) -> None:
        sizes = config.sizes
        with pi_model_sizes(modeling_pi0, sizes.gemma_sizes(), sizes.vocab_size, sizes.vision_sizes()):
            super().__init__(config, **kwargs)
