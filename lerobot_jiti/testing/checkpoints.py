"""Save a built test base the way `lerobot-train` saves a policy (config, weights, both processors), and the neutral
normalizer statistics the test bases are built with."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)


def neutral_stats(state_dim: int, action_dim: int) -> dict[str, dict[str, Any]]:
    """Normalizer statistics that leave values alone for every mode (mean 0, std 1, min / q01 -1, max / q99 1), for
    the state and the action of a test base."""
    import torch

    def neutral(dim: int) -> dict[str, Any]:
        low, high = -torch.ones(dim), torch.ones(dim)
        return {"mean": torch.zeros(dim), "std": torch.ones(dim), "min": low, "max": high, "q01": low, "q99": high}

    return {"observation.state": neutral(state_dim), "action": neutral(action_dim)}


def save_like_lerobot_train(policy: Any, preprocessor: Any, postprocessor: Any, output_dir: Path, what: str) -> Path:
    """Write the checkpoint folder (and `tiny_model_info.json` with the parameter count) and return it."""
    output_dir = Path(output_dir)
    policy.save_pretrained(output_dir)
    preprocessor.save_pretrained(output_dir)
    postprocessor.save_pretrained(output_dir)
    num_params = sum(p.numel() for p in policy.parameters())
    (output_dir / "tiny_model_info.json").write_text(json.dumps({"num_params": num_params}, indent=2))
    logger.info("%s (%d parameters) written to %s", what, num_params, output_dir)
    return output_dir
