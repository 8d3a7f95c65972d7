""".ci/venv.sh, the set-up every script and CI share: two callers at once take turns on the venv.

Each call re-installs the project into the venv with pip, and the first builds the venv. Two at once (the
quickstart in one terminal, the tests in another) used to run two pips side by side, or delete a venv another
caller was still building. A stand-in venv whose `pip` logs when it starts and ends shows whether they overlap.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

FAKE_PIP = """#!/usr/bin/env bash
echo "start $$" >> "{log}"
sleep 1
echo "end $$" >> "{log}"
"""


def test_two_callers_at_once_take_turns_and_both_get_the_venv(tmp_path):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / ".complete").touch()  # already built: each call only re-installs the project (the fake pip)
    log = tmp_path / "pip.log"
    pip = venv / "bin" / "pip"
    pip.write_text(FAKE_PIP.format(log=log))
    pip.chmod(0o755)
    env = dict(os.environ, LEROBOT_JITI_VENV=str(venv))
    callers = [subprocess.Popen(["bash", str(REPO / ".ci" / "venv.sh")], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [caller.communicate(timeout=60) for caller in callers]
    assert [caller.returncode for caller in callers] == [0, 0], [err for _, err in outputs]
    assert [out.strip() for out, _ in outputs] == [str(venv)] * 2  # both print the venv's path
    events = log.read_text().split()[::2]
    assert events == ["start", "end", "start", "end"]  # one pip at a time, never two interleaved
