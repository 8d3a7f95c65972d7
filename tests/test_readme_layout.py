"""README's Layout section matches the package tree: every path it names exists, and every module and
sub-package of `lerobot_jiti/` is named there (directly, or inside a line that lists a folder's files)."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "lerobot_jiti"


def layout_block() -> list[str]:
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Layout", 1)[1]
    return section.split("```", 2)[1].splitlines()


def named_paths() -> set[str]:
    """Paths the layout names, relative to lerobot_jiti/ (`folder/` lines and the files listed on them)."""
    names: set[str] = set()
    folder = ""
    for line in layout_block():
        if not line.startswith("  "):
            continue
        if line.startswith(" " * 8):  # a continued description: the files it lists belong to the last folder
            text = line
        else:
            entry, _, text = line.strip().partition(" ")
            folder = entry if entry.endswith("/") else str(Path(entry).parent) + "/"
            names.add(entry.rstrip("/"))
        for file in re.findall(r"(?<![\w/.])([a-z_0-9]+\.py)\b", text):
            names.add((folder if folder != "./" else "") + file)
    return {name.removeprefix("./") for name in names}


def test_every_path_the_layout_names_exists():
    missing = sorted(name for name in named_paths() if not (PACKAGE / name).exists())
    assert missing == [], f"README's Layout names paths that are not in lerobot_jiti/: {missing}"


def test_every_module_of_the_package_is_in_the_layout():
    named = named_paths()
    modules = [path.relative_to(PACKAGE).as_posix() for path in PACKAGE.glob("*.py") if path.name != "__init__.py"]
    modules += [path.relative_to(PACKAGE).as_posix() for path in PACKAGE.glob("*/") if (path / "__init__.py").exists()]
    modules += [path.relative_to(PACKAGE).as_posix() for path in PACKAGE.glob("policies/jiti/*.py")
                if path.name != "__init__.py"]
    unnamed = sorted(module for module in modules
                     if module not in named and not any(name.startswith(module + "/") for name in named))
    assert unnamed == [], f"README's Layout does not mention: {unnamed}"
