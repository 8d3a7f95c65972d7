"""`lerobot-jiti-report compare`: paired variants, Wilson intervals and McNemar tests, checked by hand."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_jiti.report.significance import episode_keys, mcnemar_exact, pair_outcomes, wilson_interval

REPORT = str(Path(sys.executable).with_name("lerobot-jiti-report"))


def test_wilson_interval_known_values():
    low, high = wilson_interval(8, 10)  # textbook value: 0.490 .. 0.943
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 0)


def test_mcnemar_exact_by_hand():
    # 6 pairs where only the first succeeds, 1 where only the second does: p = 2 * (1 + 7) / 2^7
    first = [True] * 6 + [False] + [True] * 5 + [False] * 3
    second = [False] * 6 + [True] + [True] * 5 + [False] * 3
    result = mcnemar_exact(first, second)
    assert (result["first_only"], result["second_only"], result["pairs"]) == (6, 1, 15)
    assert result["p_value"] == pytest.approx(2 * 8 / 128)
    assert mcnemar_exact([True, False], [True, False])["p_value"] == 1.0


def records(task: str, outcomes: list[bool], order: list[int] | None = None) -> list[dict]:
    rows = [{"task": task, "init_state": i, "task_success": True, "elegant_success": o} for i, o in enumerate(outcomes)]
    return [rows[i] for i in order] if order else rows


def test_pairing_follows_task_and_init_state_not_file_order():
    a = records("T-0", [True, False, True])
    b = records("T-0", [False, False, True], order=[2, 0, 1])  # async envs finish in another order
    assert pair_outcomes(a, b, "elegant_success") == ([True, False, True], [False, False, True])
    assert episode_keys([{"task": "T-0", "init_state": 0}] * 2) == [("T-0", 0, 0), ("T-0", 0, 1)]
    with pytest.raises(ValueError, match="not paired"):
        pair_outcomes(a, records("T-1", [True]), "elegant_success")


def write_run(folder: Path, env_rows: list[dict], jiti_rows: list[dict] | None = None) -> Path:
    folder.mkdir(parents=True)
    (folder / "libero_elegant_episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in env_rows))
    if jiti_rows is not None:
        (folder / "jiti_episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in jiti_rows))
    return folder


def test_compare_cli_table_and_json(tmp_path):
    base = write_run(tmp_path / "base", records("T-0", [False] * 8 + [True] * 2))
    full = write_run(tmp_path / "full", records("T-0", [True] * 7 + [False] * 3),
                     [{"interventions": 10, "decisions": 10}] * 10)
    jiti = write_run(tmp_path / "jiti", records("T-0", [True] * 8 + [False, True]),
                     [{"interventions": 3, "decisions": 10, "decision_ms": [4.0, 6.0, float("nan")]}] * 10)
    (jiti / "command.txt").write_text(f"lerobot-eval --policy.path={tmp_path}/ckpt --env.type=libero_elegant\n")
    output = tmp_path / "compare.json"
    result = subprocess.run([REPORT, "compare", f"--variant=base={base}", f"--variant=full={full}",
                             f"--variant=jiti={jiti}", "--pair=jiti:base", "--pair=jiti:full", f"--output={output}"],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    report = json.loads(output.read_text())
    assert report["variants"]["jiti"]["overall"]["esr"] == 90.0
    assert report["variants"]["base"]["overall"]["esr_ci95"] == [round(100 * v, 2) for v in wilson_interval(2, 10)]
    jiti_vs_base, jiti_vs_full = report["pairs"]
    assert (jiti_vs_base["esr"]["first_only"], jiti_vs_base["esr"]["second_only"]) == (8, 1)
    assert jiti_vs_base["esr"]["p_value"] == pytest.approx(2 * (1 + 9) / 2**9)  # 2 * (C(9,0) + C(9,1)) / 2^9
    assert report["variants"]["jiti"]["overall"]["decision_ms_median"] == 5.0
    assert jiti_vs_full["intervention_ratio"] == 0.3 and "intervention_ratio" not in jiti_vs_base
    assert math.isclose(jiti_vs_full["sr"]["p_value"], 1.0)
    provenance = report["provenance"]
    assert provenance["commands"] == {"jiti": "lerobot-eval --policy.path=ckpt --env.type=libero_elegant"}
    assert provenance["collected_on"]["cpu_cores"] >= 1 and provenance["collected_on"]["torch"]
    assert provenance["collected_on"]["mujoco"] and f"mujoco {provenance['collected_on']['mujoco']}" in result.stdout
    assert f"Collected on {provenance['collected_on']['machine']}" in result.stdout
    assert "| jiti vs base | 10 | 8 / 1 |" in result.stdout
    assert "| T-0 | 100 / 20 (n=10) | 100 / 70 (n=10) | 100 / 90 (n=10) |" in result.stdout and output.with_suffix(".md").read_text() == result.stdout
    bad = subprocess.run([REPORT, "compare", f"--variant=base={base}", "--pair=jiti:base"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "not among the variants" in bad.stderr
