"""The README's main job: examples/quickstart.sh evaluates the shipped demo checkpoint with lerobot-eval on
LIBERO-Elegant (base alone and with JITI, same episodes) and prints the ESR tables."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CHECKPOINT = REPO / "examples" / "checkpoints" / "jiti_libero_elegant"
BIN = Path(sys.executable).parent


def test_shipped_checkpoint_is_small_self_contained_and_calibrated():
    from lerobot_jiti.policies.jiti.base_loading import EMBEDDED_BASE_DIR
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    total = sum(f.stat().st_size for f in CHECKPOINT.rglob("*") if f.is_file())
    assert total < 12 * 2**20, f"the shipped checkpoint grew to {total / 2**20:.1f} MB"
    config = json.loads((CHECKPOINT / "config.json").read_text())
    assert config["type"] == "jiti" and config["mode"] == "jiti" and config["num_candidates"] >= 2
    assert math.isfinite(config["threshold"]) and config["threshold"] > 0  # calibrated, not the default
    base_config = json.loads((CHECKPOINT / EMBEDDED_BASE_DIR / "config.json").read_text())
    assert base_config["type"] == "diffusion" and base_config["pretrained_path"] is None  # no trainer's folder
    policy = JitiPolicy.from_pretrained(CHECKPOINT)
    assert type(policy.base).__name__ == "DiffusionPolicy"
    assert Path(policy.config.base_policy_path) == CHECKPOINT / EMBEDDED_BASE_DIR  # never the trainer's path


def test_shipped_checkpoint_runs_in_lerobot_eval_on_libero_elegant(tmp_path):
    """The quickstart's evaluation, lighter: the shipped checkpoint, JITI on, one shortened T-0 episode; its verdict
    and decisions are the recorded golden ones (tests/policies/test_golden_decisions.py)."""
    from lerobot_jiti.policies.jiti.base_loading import EMBEDDED_BASE_DIR
    from tests.policies.test_golden_decisions import assert_same_eval, golden_record, shipped_checkpoint_eval

    run = shipped_checkpoint_eval(tmp_path)
    assert [(e["task"], e["steps"]) for e in run["env_episodes"]] == [("T-0", 40)]
    jiti = run["jiti_episodes"]
    chunk = json.loads((CHECKPOINT / EMBEDDED_BASE_DIR / "config.json").read_text())["n_action_steps"]
    assert len(jiti) == 1 and len(jiti[0]["steps"]) == math.ceil(40 / chunk)
    assert all(math.isfinite(q) for q in jiti[0]["q"])  # the critic scored every decision
    assert_same_eval(run, golden_record()["shipped_checkpoint_eval"])


@pytest.mark.long  # the README's whole main job (~4.5 min); the default run has its lighter twin above
@pytest.mark.slow
def test_quickstart_prints_esr_tables_of_base_and_jiti(tmp_path):
    out = tmp_path / "quickstart"
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}", EPISODES_PER_TASK="1")
    result = subprocess.run(["bash", str(REPO / "examples" / "quickstart.sh"), str(out)], capture_output=True,
                            text=True, env=env, timeout=1200)
    assert result.returncode == 0, result.stderr[-4000:]
    comparison = json.loads((out / "comparison.json").read_text())
    for name in ("base", "jiti"):
        variant = comparison["variants"][name]
        assert variant["overall"]["episodes"] == 8
        assert sorted(variant["tasks"]) == [f"T-{i}" for i in range(8)]
        overall = variant["overall"]
        assert f"| {name} | 8 | {overall['sr']:.1f} " in result.stdout  # the printed table is the measured one
    assert comparison["variants"]["base"]["overall"]["interventions_per_episode"] == 0
    jiti = [json.loads(line) for line in (out / "jiti" / "jiti_episodes.jsonl").read_text().splitlines()]
    assert len(jiti) == 8 and all(e["decisions"] > 0 for e in jiti)
    for heading in ("## base", "## jiti", "## jiti vs base", *(f"| T-{i} |" for i in range(8))):
        assert heading in result.stdout

