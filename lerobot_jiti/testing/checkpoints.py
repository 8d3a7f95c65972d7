"""Save a built test base the way `lerobot-train` saves a policy: config, weights, both processors."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)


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
