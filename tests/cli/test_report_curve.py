"""`lerobot-jiti-report curve`: a learning curve from per-checkpoint lerobot-eval folders, checked by hand."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from lerobot_jiti.report.significance import wilson_interval
from tests.cli.test_report_compare import write_run

REPORT = str(Path(sys.executable).with_name("lerobot-jiti-report"))


def rows(task: str, sr: int, esr: int, n: int = 10) -> list[dict]:
    """n episodes of `task`: the first `sr` task-successful, the first `esr` of them also elegant."""
    return [{"task": task, "init_state": i, "task_success": i < sr, "elegant_success": i < esr} for i in range(n)]


def test_curve_cli_orders_checkpoints_and_puts_the_demonstrator_beside_them(tmp_path):
    late = write_run(tmp_path / "curve" / "010000", rows("T-0", 8, 3) + rows("T-7", 6, 1))
    early = write_run(tmp_path / "curve" / "002000", rows("T-0", 2, 0) + rows("T-7", 0, 0))
    demos = tmp_path / "data" / "benchmark" / "meta"
    demos.mkdir(parents=True)
    demonstrations = rows("T-0", 9, 5) + rows("T-7", 10, 4) + rows("T-3", 10, 10)  # T-3: not evaluated, left out
    (demos / "elegance_episodes.json").write_text(json.dumps(demonstrations))
    output = tmp_path / "learning_curve.json"
    result = subprocess.run([REPORT, "curve", f"--checkpoint=10000={late}", f"--checkpoint=2000={early}",
                             f"--demonstrator={demos.parent}", f"--output={output}"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    curve = json.loads(output.read_text())
    assert curve["steps"] == [2000, 10000]
    assert curve["points"]["10000"]["overall"]["sr"] == 70.0 and curve["points"]["10000"]["overall"]["esr"] == 20.0
    assert curve["points"]["2000"]["tasks"]["T-7"]["sr"] == 0.0
    assert curve["points"]["10000"]["overall"]["sr_ci95"] == [round(100 * v, 2) for v in wilson_interval(14, 20)]
    assert curve["demonstrator"]["overall"]["episodes"] == 20 and curve["demonstrator"]["overall"]["sr"] == 95.0
    assert set(curve["demonstrator"]["tasks"]) == {"T-0", "T-7"}
    assert "| 10 000 | 20 | 70.0 [48.1, 85.5] | 20.0 [8.1, 41.6] | 80 / 30 | 60 / 10 |" in result.stdout
    assert "| demonstrator | 20 | 95.0 " in result.stdout
    assert output.with_suffix(".md").read_text() + f"plot: {output.with_suffix('.png')}\n" == result.stdout
    assert output.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_curve_cli_refuses_a_checkpoint_without_a_step(tmp_path):
    run = write_run(tmp_path / "run", rows("T-0", 1, 0))
    result = subprocess.run([REPORT, "curve", f"--checkpoint=last={run}", f"--output={tmp_path / 'c.json'}"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--checkpoint must be STEP=DIR with an integer step" in result.stderr
    result = subprocess.run([REPORT, "curve", f"--checkpoint=5={run}", f"--demonstrator={tmp_path}",
                             f"--output={tmp_path / 'c.json'}"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--demonstrator takes the root of a dataset" in result.stderr
    assert not (tmp_path / "c.json").exists()
