"""Every plugin tool's `--help` (and each sub-command's) prints its own usage without importing torch or
LeRobot, which alone take several seconds on a 2-core CPU: the structural half of the "--help under 3 s"
target, whose wall times `lerobot-jiti-bench help` measures. Each runs in a new process, as a user starts it."""

from __future__ import annotations

import re

import pytest

from lerobot_jiti.bench.help_time import SUB_COMMANDS, help_probe, plugin_tools

LEROBOT_STYLE = re.compile(r"^--[a-z][a-z0-9_]*(\.[a-z][a-z0-9_]*)*$")
# LeRobot's own lerobot-train (table columns read from memory): its --help lists LeRobot's config classes.
LEROBOT_WRAPPERS = {"lerobot-jiti-train"}
COMMANDS = [(tool,) for tool in plugin_tools() if tool not in LEROBOT_WRAPPERS] + [
    (tool, sub) for tool, subs in SUB_COMMANDS.items() for sub in subs
]


def test_every_installed_tool_is_covered():
    assert len(plugin_tools()) >= 10
    assert set(SUB_COMMANDS) <= set(plugin_tools())


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_help_prints_its_own_usage_without_torch(command):
    probe = help_probe(*command)
    assert probe["exit_code"] == 0, probe["text"][-2000:]
    assert probe["text"].startswith(f"usage: {' '.join(command)}"), probe["text"][:300]
    assert not probe["imported_torch"], f"`{' '.join(command)} --help` imports torch"


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_every_option_is_in_lerobots_flag_style(command):
    """One flag style across the plugin's tools: LeRobot's `--snake_case`, grouped with dots (`--dataset.root`)."""
    probe = help_probe(*command)
    options = set(re.findall(r"(?<![\w-])--[A-Za-z][\w-]*(?:\.[\w-]+)*", probe["text"]))
    assert options, probe["text"][:300]
    assert not [o for o in options if not LEROBOT_STYLE.match(o)], probe["text"]
