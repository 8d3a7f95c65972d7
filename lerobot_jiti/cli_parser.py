"""The argument parser of every plugin tool: LeRobot's flag style, short errors that suggest the right flag.

LeRobot's commands take `--snake_case` options, grouped with dots (`--dataset.root`, `--policy.path`), and
booleans as `--flag=true`. The plugin's own tools (`lerobot-jiti-*`) parse with `FlagParser`, so a user types
one style everywhere:
- an option named any other way (`--output-root`, `--Root`) is refused where the tool defines it;
- an unknown option ends in one short line that names the closest real one (`--num_candidate`: did you mean
  `--num_candidates`?), or the new name of a renamed one, instead of the whole usage text;
- prefixes of options are not accepted (LeRobot's parser does not accept them either);
- `add_switch` gives booleans that read `--cameras`, `--cameras=true` and `--cameras=false`.
Standard library only: `--help` of every tool stays fast.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Mapping, Sequence

#: a long option in LeRobot's style: lower-case snake_case words, optionally grouped with dots
_OPTION_STYLE = re.compile(r"^--[a-z][a-z0-9_]*(\.[a-z][a-z0-9_]*)*$")
#: how `--switch=<value>` may be spelled (LeRobot's parser writes booleans as true / false)
_SWITCH_VALUES = {"true": True, "True": True, "false": False, "False": False}


class FlagParser(argparse.ArgumentParser):
    """`argparse.ArgumentParser` held to LeRobot's flag style, with one-line errors for unknown options.

    Args (beyond argparse's):
        renamed: old option -> its current name, for options a release renamed; an old name on the command
            line is refused with the new one named.
        passthrough_prefix: options with this prefix that the parser does not define (e.g. `--policy.` for any
            jiti setting) are left to the tool: `parse_known_args` returns them, `parse_args` refuses them.
    """

    def __init__(self, *args, renamed: Mapping[str, str] | None = None, passthrough_prefix: str | None = None,
                 **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self.renamed = dict(renamed or {})
        self.passthrough_prefix = passthrough_prefix

    def add_argument(self, *names: str, **kwargs) -> argparse.Action:
        for name in names:
            if name.startswith("--") and not _OPTION_STYLE.match(name):
                raise ValueError(f"option {name} of {self.prog} is not in LeRobot's style (--snake_case, "
                                 "groups with dots): name it e.g. " + _lerobot_spelling(name))
        return super().add_argument(*names, **kwargs)

    def add_switch(self, name: str, help: str, default: bool = False) -> argparse.Action:
        """A boolean option: `--name` or `--name=true` sets it, `--name=false` clears it. It never takes the next
        word as its value, so `--json ROOT` still reads ROOT as the positional argument."""
        dest = name.lstrip("-").replace(".", "_")
        action = self.add_argument(name, action="store_const", const=True, default=default, dest=dest,
                                   help=f"{help} ({name}=false to turn off)" if default else help)
        for spelling, value in _SWITCH_VALUES.items():  # argparse matches a whole `--name=value` word first
            super().add_argument(f"{name}={spelling}", action="store_const", const=value, dest=dest,
                                 help=argparse.SUPPRESS)
        return action

    def parse_known_args(self, args: Sequence[str] | None = None, namespace=None):
        # An unknown option is named before argparse's own checks: a required option that the typo was meant to
        # be would otherwise be reported missing, and the typo not at all.
        known = set(self._known_options())
        for arg in sys.argv[1:] if args is None else args:
            option = arg.split("=", 1)[0]
            passed_through = self.passthrough_prefix is not None and option.startswith(self.passthrough_prefix)
            if option.startswith("--") and option != "--" and option not in known and not passed_through:
                self.exit(2, f"{self.prog}: error: {self.explain_unknown([arg])} (all options: {self.prog} --help)\n")
        return super().parse_known_args(args, namespace)

    def parse_args(self, args: Sequence[str] | None = None, namespace=None) -> argparse.Namespace:
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            self.exit(2, f"{self.prog}: error: {self.explain_unknown(extras)} (all options: {self.prog} --help)\n")
        return parsed

    def explain_unknown(self, extras: Sequence[str]) -> str:
        """What is wrong with the first unknown argument, with the option the user most likely meant."""
        first = extras[0]
        if not first.startswith("-"):
            return f"unexpected argument {first!r}"
        option = first.split("=", 1)[0]
        if option in self.renamed:
            return f"unknown option {option}: it is {self.renamed[option]} now (LeRobot's flag style)"
        known = self._known_options()
        spelled = _lerobot_spelling(option)
        if spelled in known:
            return f"unknown option {option}: did you mean {spelled}? (LeRobot's flag style: --snake_case)"
        close = difflib.get_close_matches(spelled, known, n=1, cutoff=0.6)
        if close:
            return f"unknown option {option}: did you mean {close[0]}?"
        return f"unknown option {option}"

    def _known_options(self) -> list[str]:
        actions = list(self._actions)
        for action in self._actions:  # a sub-command's options, for a flag given before its sub-command name
            if isinstance(action, argparse._SubParsersAction):
                actions += [a for parser in action.choices.values() for a in parser._actions]
        return sorted({name for action in actions for name in action.option_strings
                       if name.startswith("--") and "=" not in name})


def _lerobot_spelling(option: str) -> str:
    """`--Output-Root` -> `--output_root`: the same words in LeRobot's style."""
    return "--" + option.lstrip("-").lower().replace("-", "_")
