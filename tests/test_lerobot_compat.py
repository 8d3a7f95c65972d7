"""The LeRobot internals the plugin relies on (`lerobot_jiti/lerobot_compat.py`) exist in the installed LeRobot,
and a missing one fails with a message naming it and the release to install, not an AttributeError deep inside."""

from __future__ import annotations

from importlib.metadata import version

import pytest
import torch

from lerobot_jiti import lerobot_compat


def test_installed_lerobot_is_the_release_line_the_internals_were_read_from():
    assert version("lerobot").startswith(lerobot_compat.TESTED_LEROBOT + "."), (
        f"lerobot {version('lerobot')} is installed; lerobot_compat.py was read from {lerobot_compat.TESTED_LEROBOT}.x: "
        "re-check every entry of INTERNALS against the new release, then update TESTED_LEROBOT"
    )


def test_every_internal_the_plugin_uses_exists():
    assert lerobot_compat.missing_internals() == []


def test_the_check_notices_a_missing_internal(monkeypatch):
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionModel

    monkeypatch.delattr(DiffusionModel, "_prepare_global_conditioning")
    assert [entry.split(" ")[0] for entry in lerobot_compat.missing_internals()] == [
        "lerobot.policies.diffusion.modeling_diffusion:DiffusionModel._prepare_global_conditioning"
    ]


def test_no_private_lerobot_name_is_reached_outside_the_compat_module():
    """Every LeRobot internal is reached through lerobot_compat: an attribute access `.<name>` of the ones INTERNALS
    lists appears nowhere else in the package."""
    import re
    from pathlib import Path

    package = Path(lerobot_compat.__file__).parent
    names = {path.split(":")[-1].split(".")[-1] for _, path, _ in lerobot_compat.INTERNALS}  # each's own name
    reached = re.compile(r"\.(" + "|".join(names) + r")\b")
    offenders = [f"{path.relative_to(package)}: {match.group(0)}" for path in package.rglob("*.py")
                 if path.name != "lerobot_compat.py" for match in reached.finditer(path.read_text())]
    assert offenders == []


def test_a_missing_internal_is_named_with_the_release_to_install():
    class PolicyWithoutIt:
        pass

    with pytest.raises(lerobot_compat.LeRobotInternalsChanged, match=r"SmolVLAPolicy\._prepare_batch.*lerobot==0\.6"):
        lerobot_compat.smolvla_prepare_batch(PolicyWithoutIt(), {})
    with pytest.raises(lerobot_compat.LeRobotInternalsChanged, match="mid_modules"):
        lerobot_compat.diffusion_global_conditioning_dim(PolicyWithoutIt())


def test_normalize_actions_uses_the_base_statistics(tiny_diffusion):
    from lerobot_jiti.policies.jiti.base_loading import load_processors

    preprocessor, _ = load_processors(tiny_diffusion, device="cpu")
    actions = torch.zeros(3, 7)
    normalized = lerobot_compat.normalize_actions(preprocessor, actions)
    through_the_pipeline = preprocessor({"action": actions, "observation.state": torch.zeros(3, 8),
                                         "observation.environment_state": torch.zeros(3, 6)})["action"]
    torch.testing.assert_close(normalized, through_the_pipeline)
