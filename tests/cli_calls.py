"""Call a console script's `main(argv)` inside the test process.

Each `lerobot-jiti-*` command is `main(argv)` of its module (pyproject's `[project.scripts]`), so calling `main`
with the user's arguments is the same entry point without a new interpreter. That saves the ~10 s a subprocess
spends importing torch and LeRobot (measured on the 2-core CI machine), which is most of a refusal test's time.
Every command keeps at least one subprocess test (its installed script, its exit status), e.g. `--help`; the
refusal cases go through here.
"""

from __future__ import annotations

import contextlib
import gc
import io
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class CliResult:
    """What a shell sees of one command: the exit status and the two streams."""

    returncode: int
    stdout: str
    stderr: str


def call_main(main: Callable[[list[str]], object], *args: str) -> CliResult:
    """Run `main(list(args))` with stdout/stderr captured; `SystemExit` becomes the exit status.

    An exception other than `SystemExit` propagates, so a refusal that would have been a traceback for the user
    fails the test with that traceback.
    """
    out, err = io.StringIO(), io.StringIO()
    returncode = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
        except SystemExit as exit_:
            code = exit_.code
            returncode = code if isinstance(code, int) else (0 if code is None else 1)
            if isinstance(code, str):
                err.write(code + "\n")  # sys.exit("message") prints the message, as the interpreter would
    return CliResult(returncode, out.getvalue(), err.getvalue())


def call_lerobot_script(main: Callable[[], object], *args: str) -> CliResult:
    """Run a LeRobot script's `main()` (e.g. `lerobot.scripts.lerobot_eval.main`, what `lerobot-eval` runs)
    with `sys.argv = [script, *args]`, as the installed script would.

    LeRobot's `init_logging()` replaces the root logger's handlers; they are restored afterwards so the test
    process's logging (pytest's capture included) is as before.
    """
    # robosuite's first import keeps its importer's frames alive: first imported inside `lerobot-eval` (to build
    # a LIBERO env) it would pin eval_main's frame, and with it the jiti policy whose release writes its episodes.
    import robosuite  # noqa: F401

    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    argv = sys.argv
    sys.argv = [getattr(main, "__module__", "lerobot-script"), *args]
    try:
        result = call_main(lambda _: main(), *args)
        gc.collect()  # what the script built is released now, as at its exit (e.g. jiti's per-episode log)
        return result
    finally:
        sys.argv = argv
        for handler in root.handlers:
            if handler not in handlers:
                handler.close()
        root.handlers[:] = handlers
        root.setLevel(level)
