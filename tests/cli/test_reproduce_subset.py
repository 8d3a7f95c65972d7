"""examples/reproduce/ stages 5 and 6 on a subset of the variants (VARIANTS, EVAL_DIR): the quick first look of
the stage README, on the committed per-episode logs of its 10-episode run (progress/eval_quick10/)."""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
STAGES = REPO / "examples" / "reproduce"
QUICK_LOGS = STAGES / "progress" / "eval_quick10"
SUBSET = ("base", "jiti", "full")


def _stage(name: str, tmp_path: Path, **settings: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               WORK=str(tmp_path / "work"), **settings)
    return subprocess.run(["bash", str(STAGES / name)], capture_output=True, text=True, env=env, timeout=300)


def _completed_eval_dir(tmp_path: Path) -> Path:
    """An EVAL_DIR holding the three variants of the quick look as stage 5 leaves them (logs + `complete`)."""
    eval_dir = tmp_path / "eval_quick10"
    for variant in SUBSET:
        folder = eval_dir / variant
        folder.mkdir(parents=True)
        for log in ("libero_elegant_episodes", "jiti_episodes"):
            (folder / f"{log}.jsonl").write_bytes(gzip.decompress((QUICK_LOGS / f"{variant}.{log}.jsonl.gz").read_bytes()))
        (folder / "complete").touch()
    return eval_dir


def test_stage_5_refuses_a_variant_name_it_does_not_have(tmp_path):
    result = _stage("05_evaluate.sh", tmp_path, VARIANTS="base,jitti", EVAL_DIR=str(tmp_path / "eval"))
    assert result.returncode == 2
    assert "VARIANTS names 'jitti', which is not a stage-5 variant" in result.stderr.splitlines()[-1]
    assert not (tmp_path / "eval").exists()  # refused before any evaluation started


def test_a_subset_resumes_in_its_own_folder_and_stage_6_tests_only_its_pairs(tmp_path):
    eval_dir = _completed_eval_dir(tmp_path)
    resumed = _stage("05_evaluate.sh", tmp_path, VARIANTS=",".join(SUBSET), EVAL_DIR=str(eval_dir))
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert sorted(p.name for p in eval_dir.iterdir()) == sorted(SUBSET)  # nothing else evaluated

    results_path = tmp_path / "results.json"
    result = _stage("06_results.sh", tmp_path, EVAL_DIR=str(eval_dir), RESULTS=str(results_path))
    assert result.returncode == 0, result.stderr[-2000:]
    results = json.loads(results_path.read_text())
    committed = json.loads((QUICK_LOGS / "results.json").read_text())
    assert sorted(results["variants"]) == sorted(SUBSET)
    assert results["variants"]["jiti"]["overall"] == committed["variants"]["jiti"]["overall"]
    assert [(pair["first"], pair["second"]) for pair in results["pairs"]] == [("jiti", "base"), ("jiti", "full")]
