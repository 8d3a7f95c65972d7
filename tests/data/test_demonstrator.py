"""The scripted demonstrator on the benchmark's tasks: `lerobot-jiti-collect --styles` per task, and the
`lerobot-jiti-demo-check` table (its arithmetic, its refusals, and one real run)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_jiti.data.demo_check import STYLE_CRITERION, markdown_table, summarise

BIN = Path(sys.executable).parent


def run(command: list[str], check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
                            timeout=900)
    if check:
        assert result.returncode == 0, result.stderr[-4000:]
    return result


def record(style: str, init: int, task_success: bool = True, flagged: tuple[str, ...] = (), seconds: float = 30.0,
           task: str = "T-1") -> dict:
    return {"task": task, "style": style, "init_state": init, "task_success": task_success,
            "elegant_success": task_success and not flagged, "flagged": list(flagged), "steps": 200,
            "seconds": seconds}


def test_demo_check_shares_and_targets():
    records = [record("elegant", i) for i in range(9)] + [record("elegant", 9, task_success=False)]
    records += [record("off_centre", i, flagged=("target_pose",)) for i in range(8)]
    records += [record("off_centre", 8, flagged=("target_pose", "collision_free")), record("off_centre", 9)]
    table = summarise(records)["T-1"]
    assert table["elegant"]["task_success"] == 0.9 and table["elegant"]["elegant"] == 0.9
    assert table["off_centre"]["own"] == 0.9 and table["off_centre"]["only_own"] == 0.9
    assert table["elegant"]["episodes_per_minute"] == pytest.approx(2.0)
    text = markdown_table(records)
    assert "| T-1 | elegant | 10 | 90% (below target) | 90% |" in text  # task success must reach 95 %
    assert "| T-1 | off_centre | 10 | 100% | 10% | 90% | 90% | 2.0 |" in text


def test_demo_check_refuses_bad_arguments(tmp_path):
    log = tmp_path / "log.jsonl"
    result = run([str(BIN / "lerobot-jiti-demo-check"), f"--log={log}", "--init-states=0"], check=False)
    assert result.returncode == 2 and "--init-states must be within 1..50" in result.stderr
    result = run([str(BIN / "lerobot-jiti-demo-check"), f"--log={log}", "--styles=wobbly"], check=False)
    assert result.returncode == 2 and "unknown style(s) ['wobbly']" in result.stderr
    result = run([str(BIN / "lerobot-jiti-demo-check"), f"--log={log}", "--tasks=T-9"], check=False)
    assert result.returncode == 2 and "unknown LIBERO-Elegant task 'T-9'" in result.stderr


def test_collect_refuses_styles_a_task_cannot_show(tmp_path):
    result = run([str(BIN / "lerobot-jiti-collect"), f"--output-root={tmp_path / 'ds'}", "--tasks=T-2",
                  "--styles=off_centre"], check=False)
    assert result.returncode == 2 and "none of --styles off_centre can be shown on T-2" in result.stderr
    assert not (tmp_path / "ds").exists()
    result = run([str(BIN / "lerobot-jiti-collect"), f"--output-root={tmp_path / 'ds'}", "--styles=wobbly"], check=False)
    assert result.returncode == 2 and "unknown style(s) ['wobbly']" in result.stderr


@pytest.mark.long
@pytest.mark.slow
def test_demo_check_runs_and_resumes(tmp_path):
    log = tmp_path / "checks.jsonl"
    command = [str(BIN / "lerobot-jiti-demo-check"), f"--log={log}", "--tasks=T-1", "--styles=elegant",
               "--init-states=1"]
    result = run(command)
    assert "| T-1 | elegant | 1 | 100% | 100% |" in result.stdout, result.stdout
    rerun = run(command)  # everything logged already: nothing runs again
    assert len(log.read_text().splitlines()) == 1 and rerun.stdout == result.stdout


#: (task, a violation style it shows): collected through the CLI with --styles, one episode each
VIOLATION_OF_TASK = {"T-0": "collision", "T-1": "premature_release", "T-2": "collision", "T-3": "misaligned",
                     "T-4": "collision", "T-5": "misaligned"}


@pytest.mark.parametrize(
    ("task", "style"),
    [("T-1", "elegant")]
    + [pytest.param(task, style, marks=(pytest.mark.long, pytest.mark.slow))
       for task in VIOLATION_OF_TASK for style in ("elegant", VIOLATION_OF_TASK[task]) if (task, style) != ("T-1", "elegant")],
)
def test_collect_shows_the_requested_style_on_each_task(tmp_path, task, style):
    root = tmp_path / "ds"
    run([str(BIN / "lerobot-jiti-collect"), f"--output-root={root}", "--repo-id=local/d", f"--tasks={task}",
         "--episodes-per-task=1", f"--styles={style}", "--seed=3"])
    (episode,) = json.loads((root / "meta" / "elegance_episodes.json").read_text())
    assert episode["task"] == task and episode["style"] == style and episode["task_success"], episode
    violated = {criterion for criterion, ok in episode["criteria"].items() if not ok}
    if style == "elegant":
        assert episode["elegant_success"] and not violated, episode["violations"]
    else:
        assert STYLE_CRITERION[style] in violated and not episode["elegant_success"], episode["violations"]
    segments = json.loads((root / "meta" / "elegance_segments.json").read_text())["segments"]
    assert any(s["label"] == ("elegant" if style == "elegant" else "violation") for s in segments)


def test_readme_demonstrator_table_is_the_committed_logs():
    """The README's demonstrator table is what `lerobot-jiti-demo-check --table-only` prints from the committed
    log (re-render it with that command after a new run)."""
    from lerobot_jiti.data.demo_check import load_log

    root = Path(__file__).resolve().parents[2]
    records = load_log(root / "docs" / "demonstrator" / "checks.jsonl")
    assert records, "docs/demonstrator/checks.jsonl is missing"
    readme = (root / "README.md").read_text()
    start = readme.index("<!-- demo-check: generated by")
    block = readme[readme.index("\n", start) + 1 : readme.index("<!-- end demo-check -->")]
    assert block == markdown_table(records)
