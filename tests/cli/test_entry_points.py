"""The `lerobot-jiti-*` scripts are the `main` functions the in-process CLI tests call (tests/cli_calls.py)."""

from __future__ import annotations

import sys
import tomllib
from importlib.metadata import entry_points
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_installed_scripts_are_the_declared_main_functions():
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    installed = {ep.name: ep for ep in entry_points(group="console_scripts") if ep.name in declared}
    assert set(installed) == set(declared), "reinstall the project (pip install -e .): scripts are missing"
    for name, target in declared.items():
        assert installed[name].value == target
        assert installed[name].load().__name__ == "main"
        assert (Path(sys.executable).parent / name).is_file(), f"{name} is not on the venv's bin/"
