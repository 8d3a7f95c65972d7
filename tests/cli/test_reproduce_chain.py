"""examples/reproduce/: the stage scripts rerun end to end at smoke size (the stage README's smoke pass, one
evaluation episode per variant): collection, base training, the base's learning curve, critic training, the
critics' ranking check on held-out episodes, calibration, the branching check, paired evaluation of every variant
the first pass runs, results.json and the shipped checkpoint, every stage through the project's and LeRobot's own
CLIs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_jiti.report.compare import to_markdown as comparison_markdown

REPO = Path(__file__).resolve().parents[2]
STAGES = sorted((REPO / "examples" / "reproduce").glob("0*.sh"))
VARIANTS = {"base", "random", "full", "jiti", "jiti_binary", "jiti_n16", "jiti_median", "jiti_worst", "base_unseen",
            "jiti_unseen", "full_ensemble10", "jiti_ensemble10", "full_time", "jiti_time", "jiti_random",
            "full_medoid", "full_medoid_unseen", "full_medoid_gripper", "full_medoid_gripper_unseen"}
CRITICS = ("segment", "binary", "segment_ensemble10", "segment_time")
SMOKE = {"SEEN_TASKS": "T-0", "UNSEEN_TASKS": "G-bbq_sauce", "EPISODES_PER_TASK": "2", "BASE_STEPS": "20",
         "CRITIC_STEPS": "20", "CALIBRATION_EPISODES": "1", "EVAL_EPISODES": "1", "EVAL_BATCH": "1",
         "EVAL_TASK_IDS": "[0]", "CURVE_EPISODES": "1", "HELDOUT_EPISODES_PER_TASK": "1",
         "CORRECTIVE_EPISODES_PER_TASK": "1", "BRANCH_TASK_IDS": "0", "BRANCH_INIT_STATES": "0", "BRANCH_STEPS": "8",
         "BRANCH_EPISODE_LENGTH": "24", "BRANCH_DATA_LAYOUTS": "1", "BRANCH_HELDOUT_EVERY": "1",
         "BRANCH_DATA_GROUPS": "0", "BRANCH_DATA_STEPS": "8"}


@pytest.mark.slow
@pytest.mark.reproduce
def test_the_stage_scripts_rerun_end_to_end(tmp_path):
    work = tmp_path / "work"
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", WORK=str(work),
               RESULTS=str(work / "results.json"), SHIP_TO=str(tmp_path / "shipped"), **SMOKE)
    assert [stage.stem.split("_")[0] for stage in STAGES] == ["01", "02", "02b", "03", "03b", "04", "04b", "04c",
                                                                 "04d", "05", "06", "07"]
    for stage in STAGES:
        result = subprocess.run(["bash", str(stage)], capture_output=True, text=True, env=env, timeout=900)
        assert result.returncode == 0, f"{stage.name} failed:\n{result.stderr[-4000:]}"
        if stage.name == "05_evaluate.sh":  # the ranking-trained critic is a second pass, not in this run
            assert "jiti_ranked needs" in result.stderr and "left out of this run" in result.stderr

    curve = json.loads((work / "learning_curve.json").read_text())  # stage 2b: the base's one checkpoint
    assert curve["steps"] == [20] and curve["points"]["20"]["overall"]["episodes"] == 1
    assert set(curve["demonstrator"]["tasks"]) == {"T-0"} and (work / "learning_curve.png").is_file()

    critic_data = json.loads((work / "data" / "critic" / "meta" / "info.json").read_text())
    assert critic_data["total_episodes"] == 2 * 8  # the seen T-0 and the 7 other benchmark tasks, 2 each
    base_data = json.loads((work / "data" / "all" / "meta" / "info.json").read_text())
    collected = [e for split in ("seen", "unseen", "benchmark", "corrective")
                 for e in json.loads((work / "data" / split / "meta" / "elegance_episodes.json").read_text())]
    assert len(collected) == 2 * 9 + 8  # T-0, BBQ and T-1..T-7, 2 each, + 1 corrective per 8 tasks
    clean = [e for e in collected if e["recorded_action"] == "clean"]  # the base never sees recorded noise
    assert base_data["total_episodes"] == len(clean) and base_data["total_frames"] == sum(e["length"] for e in clean)
    settings = json.loads((work / "data" / "corrective" / "meta" / "elegance_collection.json").read_text())
    assert settings["noise_hold"] == 8 and settings["noise_max"] == 0.15
    for name in CRITICS:  # stage 3b: each critic ranked on the 8 held-out episodes
        ranking = json.loads((work / f"rank_{name}.json").read_text())
        assert ranking["dataset"] == str(work / "data" / "heldout") and ranking["episodes"]
        assert {e["task"] for e in ranking["episodes"]} <= {"T-0", "T-1", "T-2", "T-3", "T-4", "T-5", "T-6", "T-7"}

    for name in CRITICS:  # stage 4b: each calibrated checkpoint's candidates executed one by one
        branch = json.loads((work / f"branch_{name}.json").read_text())
        assert branch["trunks"] == [["T-0", 0]] and branch["settings"]["policy"] == str((work / f"jiti_{name}").resolve())
        assert [len(b["outcomes"]) for b in branch["branches"]] in ([], [branch["candidates"]])

    # stage 4c: the base's candidates on a layout of its own (id 1000) and a held-out one (2000), critic inputs beside
    data = {kind: json.loads((work / "branch_data" / f"{kind}_0.json").read_text()) for kind in ("train", "heldout")}
    assert data["train"]["trunks"] == [["T-0", 1000]] and data["heldout"]["trunks"] == [["T-0", 2000]]
    assert all(d["settings"]["fixed_layouts"] is False for d in data.values())
    assert (work / "branch_data" / "train_0.inputs.safetensors").is_file()
    for name in CRITICS:  # stage 4d: every critic scored on the held-out branches, nothing simulated
        heldout = json.loads((work / f"branch_heldout_{name}.json").read_text())
        assert heldout["trunks"] == [["T-0", 2000]]
        assert heldout["settings"]["rescored_from"] == [str((work / "branch_data" / "heldout_0.json").resolve())]

    results = json.loads((work / "results.json").read_text())
    assert set(results["variants"]) == VARIANTS
    assert all(v["overall"]["episodes"] == 1 for v in results["variants"].values())  # 1 task x 1 episode each
    assert results["variants"]["base"]["overall"]["interventions_per_episode"] == 0
    assert results["variants"]["full"]["overall"]["interventions_per_episode"] == results["variants"]["full"][
        "overall"]["decisions_per_episode"]  # Full-Guidance intervenes at every decision
    assert {(p["first"], p["second"]) for p in results["pairs"]} == {
        ("jiti", "base"), ("jiti", "full"), ("jiti", "jiti_binary"), ("jiti", "random"), ("random", "full"),
        ("jiti_n16", "jiti"),
        ("jiti", "jiti_median"), ("jiti", "jiti_worst"), ("jiti_unseen", "base_unseen"),
        ("full_ensemble10", "full"), ("full_ensemble10", "random"), ("jiti_ensemble10", "jiti"), ("jiti_ensemble10", "base"),
        ("full_time", "full"), ("full_time", "random"), ("jiti_time", "jiti"), ("jiti_time", "base"),
        ("jiti", "jiti_random"), ("jiti_random", "base"), ("full_medoid", "full"), ("full_medoid", "random"),
        ("full_medoid", "base"), ("full_medoid_unseen", "base_unseen"), ("full_medoid_gripper", "full_medoid"),
        ("full_medoid_gripper", "base"), ("full_medoid_gripper_unseen", "full_medoid_unseen"),
        ("full_medoid_gripper_unseen", "base_unseen")}
    assert all(p["esr"]["pairs"] == 1 for p in results["pairs"])
    commands = results["provenance"]["commands"]
    assert set(commands) == VARIANTS and all(c.startswith("lerobot-eval ") for c in commands.values())
    assert "--policy.num_candidates=16" in commands["jiti_n16"]
    for name, heads, time_scale in (("segment", 2, None), ("segment_ensemble10", 10, None), ("segment_time", 2, 520)):
        config = json.loads((work / f"jiti_{name}" / "config.json").read_text())  # stage 3's heads and time input
        assert config["critic_ensemble_size"] == heads and config["reward_scheme"] == "segment"
        assert config["critic_time_scale"] == time_scale
    assert "jiti_segment_time" in commands["jiti_time"] and "--policy.mode=full" in commands["full_time"]
    assert "jiti_segment_ensemble10" in commands["full_ensemble10"] and "--policy.mode=full" in commands["full_ensemble10"]
    assert "--policy.mode=full" in commands["full"] and "libero_elegant_unseen" in commands["jiti_unseen"]
    assert "--policy.mode=full --policy.selection=medoid" in commands["full_medoid"]
    assert "libero_elegant_unseen" in commands["full_medoid_unseen"]
    assert "--policy.selection=medoid" in commands["full_medoid_unseen"]
    assert "--policy.medoid_discrete_dims=[6]" in commands["full_medoid_gripper"].replace("\\", "")
    assert all("--env.task_ids=[0]" in c.replace("\\", "") for c in commands.values())  # one lerobot-eval per task

    # a stage-5 run stopped after its tasks' evaluations resumes by joining them, not by evaluating again
    evaluated = work / "eval" / "jiti" / "tasks" / "0" / "eval_info.json"
    evaluated_at = evaluated.stat().st_mtime_ns
    (work / "eval" / "jiti" / "complete").unlink()
    (work / "eval" / "jiti" / "libero_elegant_episodes.jsonl").unlink()
    rerun = subprocess.run(["bash", str(REPO / "examples" / "reproduce" / "05_evaluate.sh")], capture_output=True,
                           text=True, env=env, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-4000:]
    assert evaluated.stat().st_mtime_ns == evaluated_at and (work / "eval" / "jiti" / "complete").is_file()
    assert (work / "eval" / "jiti" / "libero_elegant_episodes.jsonl").read_text() == (
        work / "eval" / "jiti" / "tasks" / "0" / "libero_elegant_episodes.jsonl").read_text()
    shipped = json.loads((tmp_path / "shipped" / "config.json").read_text())
    assert shipped["type"] == "jiti" and shipped["mode"] == "jiti" and shipped["threshold"] > 0
    assert not list((tmp_path / "shipped").rglob("train_config.json"))
    card = (tmp_path / "shipped" / "README.md").read_text()  # stage 7's model card: the run's calibration and figures
    assert f"threshold tau = {shipped['threshold']}" in card
    assert comparison_markdown(json.loads((work / "results.json").read_text())) in card
