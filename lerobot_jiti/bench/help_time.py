"""`lerobot-jiti-bench help`: how long each of the plugin's command-line tools takes to print `--help`.

Each tool (and each sub-command) runs as a new process, as a user starts it, `repeats` times; the figure is
the median wall time in seconds, beside LeRobot's own `lerobot-train --help` on the same machine. Whether the
tool imported torch on the way is recorded too: torch and LeRobot alone take several seconds to import on a
2-core CPU, so a tool whose `--help` imports them cannot meet the 3 s target. `lerobot-jiti-train` is LeRobot's
`lerobot-train` (its `--help` lists LeRobot's config classes, so it imports LeRobot like `lerobot-train` does).
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import time
from importlib.metadata import entry_points
from typing import Any

from lerobot_jiti.machine import machine_label

DISTRIBUTION = "lerobot_policy_jiti"
# Sub-commands whose `--help` is their own text (a tool's top-level `--help` covers the others' list).
SUB_COMMANDS = {
    "lerobot-jiti-annotator": ("plot",),
    "lerobot-jiti-bench": ("sampling", "training", "env", "rollout", "dataloading", "help", "all"),
    "lerobot-jiti-report": ("fit", "curve", "rank", "compare"),
}
TARGET_SECONDS = 3.0
# Runs a tool's entry point with `--help` in this process and prints whether torch was imported on the way.
_PROBE = """
import json, sys
from importlib.metadata import entry_points
name, argv = sys.argv[1], sys.argv[2:]
(point,) = [p for p in entry_points(group="console_scripts") if p.name == name]
sys.argv = [name, *argv]
code = 0
try:
    point.load()()
except SystemExit as exit_:
    code = exit_.code or 0
print(json.dumps({"exit_code": code, "imported_torch": "torch" in sys.modules}), file=sys.stderr)
"""


def plugin_tools() -> list[str]:
    """The console scripts this distribution installs (lerobot-jiti-*), sorted."""
    return sorted(p.name for p in entry_points(group="console_scripts") if p.dist and p.dist.name == DISTRIBUTION)


def help_probe(tool: str, *arguments: str) -> dict[str, Any]:
    """`tool [arguments] --help` in a new Python process: its exit code, whether it imported torch, its text."""
    run = subprocess.run([sys.executable, "-c", _PROBE, tool, *arguments, "--help"], capture_output=True,
                         text=True, timeout=300)
    report = json.loads(run.stderr.strip().splitlines()[-1])
    return {**report, "text": run.stdout}


def _wall_seconds(command: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(command, capture_output=True, timeout=300, check=False)
        times.append(time.perf_counter() - start)
    return round(statistics.median(times), 3)


def bench_help(repeats: int) -> dict[str, Any]:
    """Median `--help` wall time of every plugin tool and sub-command, and of `lerobot-train --help`."""
    commands = {}
    for tool in plugin_tools():
        executable = shutil.which(tool)
        if executable is None:
            raise FileNotFoundError(f"{tool} is not on PATH: run the benchmark inside the project's venv")
        commands[tool] = [executable]
        for sub in SUB_COMMANDS.get(tool, ()):
            commands[f"{tool} {sub}"] = [executable, sub]
    seconds = {name: _wall_seconds([*command, "--help"], repeats) for name, command in commands.items()}
    torch_imported = {name: help_probe(*name.split())["imported_torch"] for name in commands}
    reference = shutil.which("lerobot-train")
    return {
        "benchmark": "help",
        "machine": machine_label(),
        "repeats": repeats,
        "target_seconds": TARGET_SECONDS,
        "help_seconds": seconds,
        "imported_torch": torch_imported,
        "over_target": sorted(name for name, value in seconds.items() if value > TARGET_SECONDS),
        "lerobot_train_help_seconds": _wall_seconds([reference, "--help"], repeats) if reference else None,
    }
