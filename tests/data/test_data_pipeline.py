"""Data pipeline: the committed sample dataset, annotate round trip and validation, collect, train on the result."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_jiti.data import segments as seg
from lerobot_jiti.data.annotate import main as annotate_main
from lerobot_jiti.data.collect import main as collect_main
from tests.cli_calls import call_main

SAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "libero_elegant_sample"
BIN = Path(sys.executable).parent
CRITERION_OF_STYLE = {
    "premature_release": "task_sequence",
    "off_centre": "target_pose",
    "misaligned": "pose_alignment",
    "collision": "collision_free",
}


def tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


def run(command: list[str], check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=900)
    if check:
        assert result.returncode == 0, result.stderr[-4000:]
    return result


def test_sample_dataset_loads_with_lerobot_and_has_the_libero_layout():
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/libero_elegant_sample", root=SAMPLE)
    info = json.loads((SAMPLE / "meta" / "info.json").read_text())
    assert info["codebase_version"].startswith("v3") and info["fps"] == 20 and info["robot_type"] == "panda"
    frame = dataset[0]
    assert frame["observation.state"].shape == (8,) and frame["action"].shape == (7,)
    assert frame["observation.environment_state"].shape == (51,)
    assert frame["task"] == "pick up the ketchup and place it in the basket"
    assert dataset.meta.total_episodes == 6 and sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file()) < 2e6


def episode_rewards(root: Path) -> dict[int, np.ndarray]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    table = LeRobotDataset("local/x", root=root).hf_dataset.select_columns(["episode_index", "next.reward"])
    table = table.with_format("numpy")
    episodes, rewards = np.asarray(table["episode_index"]), np.asarray(table["next.reward"]).reshape(-1)
    return {int(e): rewards[episodes == e] for e in np.unique(episodes)}


def test_annotate_round_trip_leaves_the_source_untouched(tmp_path):
    source = tmp_path / "source"
    shutil.copytree(SAMPLE, source)
    before = tree_digest(source)
    elegant = [s for s in seg.load(source / seg.SEGMENTS_FILE) if s.label == "elegant"]
    moved = [seg.Segment(s.episode, s.start - 5, s.end - 5, "elegant", labelled_by="human:test") for s in elegant]
    segments_file = tmp_path / "segments.json"
    seg.dump(moved, segments_file)
    run([str(BIN / "lerobot-jiti-annotate"), f"--dataset.root={source}", f"--segments={segments_file}",
         f"--new_root={tmp_path / 'annotated'}"])
    assert tree_digest(source) == before, "the source dataset changed"
    rewards = episode_rewards(tmp_path / "annotated")
    reconstructed = seg.segments_from_rewards(rewards)
    assert [(s.episode, s.start, s.end) for s in reconstructed] == [(s.episode, s.start, s.end) for s in moved]
    assert seg.load(tmp_path / "annotated" / seg.SEGMENTS_FILE) == moved
    stats = json.loads((tmp_path / "annotated" / "meta" / "stats.json").read_text())
    assert stats["next.reward"]["max"] == [1.0]
    # re-annotating the annotated copy with the binary scheme replaces the column
    rebinarised = call_main(annotate_main, f"--dataset.root={tmp_path / 'annotated'}", "--reward_scheme=binary",
                            f"--new_root={tmp_path / 'binary'}")
    assert rebinarised.returncode == 0, rebinarised.stderr[-4000:]
    binary = episode_rewards(tmp_path / "binary")
    for episode, values in binary.items():
        holds_elegant = any(s.episode == episode for s in moved)
        assert values.sum() == float(holds_elegant) and (values[-1] == 1.0) == holds_elegant


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"episode": 99, "start": 0, "end": 5, "label": "elegant"}, "segment #1 .*no episode 99"),
        ({"episode": 0, "start": 10, "end": 9999, "label": "elegant"}, "segment #1 .*end <= "),
        ({"episode": 0, "start": 0, "end": 5, "label": "nice"}, "segment #1 .*label 'nice'"),
        ({"episode": 0, "start": 0, "label": "elegant"}, r"segment #1 .*missing keys \['end'\]"),
        ({"episode": 0, "start": "a", "end": 5, "label": "elegant"}, "segment #1 .*start must be an integer"),
    ],
)
def test_malformed_segments_name_the_entry(tmp_path, entry, message):
    first = {"episode": 0, "start": 150, "end": 175, "label": "elegant"}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"format": seg.FORMAT, "segments": [first, entry]}))
    result = call_main(annotate_main, f"--dataset.root={SAMPLE}", f"--segments={path}", f"--new_root={tmp_path / 'out'}")
    assert result.returncode == 2
    assert __import__("re").search(message, result.stderr), result.stderr[-500:]
    assert not (tmp_path / "out").exists()


def test_overlapping_elegant_segments_are_refused():
    segments = [seg.Segment(0, 0, 10, "elegant"), seg.Segment(0, 5, 12, "elegant")]
    with pytest.raises(seg.SegmentsError, match="elegant segments #0 and #1 of episode 0 overlap"):
        seg.validate(segments, {0: 20})


def test_annotate_refuses_to_write_into_the_source(tmp_path):
    result = call_main(annotate_main, f"--dataset.root={SAMPLE}", f"--new_root={SAMPLE / 'x'}")
    assert result.returncode == 2 and "never edited" in result.stderr


def test_collect_refuses_a_stale_libero_config(tmp_path, monkeypatch):
    """A user's LIBERO config left pointing into a deleted venv: a clear error and no dataset, not a traceback."""
    (tmp_path / "libero").mkdir()
    (tmp_path / "libero" / "config.yaml").write_text("benchmark_root: /gone/libero\nbddl_files: /gone/bddl\n"
                                                     "init_states: /gone/init_files\n")
    monkeypatch.setenv("LIBERO_CONFIG_PATH", str(tmp_path / "libero"))
    result = run([str(BIN / "lerobot-jiti-collect"), f"--dataset.root={tmp_path / 'ds'}", "--tasks=T-0",
                  "--episodes_per_task=1"], check=False)
    assert result.returncode == 2, result.stderr[-800:]
    assert "init_states: /gone/init_files" in result.stderr and "Delete that file" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "ds").exists()


def test_collect_is_seeded_resumable_and_styles_match_verdicts(tmp_path):
    root = tmp_path / "ds"
    args = [f"--dataset.root={root}", "--dataset.repo_id=local/c", "--tasks=T-0", "--seed=7"]

    first_run = call_main(collect_main, *args, "--episodes_per_task=2")  # in this process
    assert first_run.returncode == 0, first_run.stderr[-4000:]
    first = json.loads((root / "meta" / "elegance_episodes.json").read_text())
    result = run([str(BIN / "lerobot-jiti-collect"), *args, "--episodes_per_task=3"])  # resumes after episode 2
    assert "| T-0 | 3 |" in result.stdout  # the dataset table it prints
    records = json.loads((root / "meta" / "elegance_episodes.json").read_text())
    assert [r["episode"] for r in records] == list(range(3)) and records[:2] == first
    sample = json.loads((SAMPLE / "meta" / "elegance_episodes.json").read_text())
    assert [(r["style"], r["noise"], r["length"]) for r in records] == [
        (r["style"], r["noise"], r["length"]) for r in sample[:3]
    ], "same seed, same episodes as the committed sample (the resumed one included)"
    agree = [verdict_agrees(r) for r in records + sample if r["style"] != "jittery"]
    assert sum(agree) / len(agree) >= 0.8, records

    # continuing with other draw settings, or another task plan, would silently mix two collections: refused
    other_noise = call_main(collect_main, *args, "--episodes_per_task=4", "--noise_hold=8")
    assert other_noise.returncode == 2 and "noise_hold: started with 1, now 8" in other_noise.stderr
    other_plan = call_main(collect_main, *args[:2], "--tasks=T-1,T-0", "--seed=7", "--episodes_per_task=3")
    assert other_plan.returncode == 2 and "holds episodes of T-0" in other_plan.stderr
    assert json.loads((root / "meta" / "elegance_episodes.json").read_text()) == records  # nothing added


def verdict_agrees(record: dict) -> bool:
    violated = {c for c, ok in record["criteria"].items() if not ok}
    if record["style"] == "elegant":
        return record["elegant_success"] and not violated
    return violated == {CRITERION_OF_STYLE[record["style"]]}


def test_train_the_critic_on_the_collected_dataset(tmp_path):
    from lerobot_jiti.envs.libero_elegant.tasks import ENV_STATE_DIM
    from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy

    base = build_tiny_state_policy("act", tmp_path / "act", env_dim=ENV_STATE_DIM, n_action_steps=10)
    annotated = call_main(annotate_main, f"--dataset.root={SAMPLE}", f"--new_root={tmp_path / 'annotated'}")
    assert annotated.returncode == 0, annotated.stderr[-4000:]
    run([
        str(BIN / "lerobot-train"), "--policy.type=jiti", f"--policy.base_policy_path={base}",
        f"--policy.feature_cache_dir={tmp_path / 'cache'}", "--policy.push_to_hub=false", "--policy.device=cpu",
        "--dataset.repo_id=local/annotated", f"--dataset.root={tmp_path / 'annotated'}", "--wandb.enable=false",
        f"--output_dir={tmp_path / 'train'}", "--num_workers=0", "--batch_size=8", "--steps=4", "--save_freq=4",
    ])
    assert (tmp_path / "train" / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors").is_file()


def test_stats_table_counts_the_sample():
    result = run([str(BIN / "lerobot-jiti-stats"), str(SAMPLE), "--json"])
    stats = json.loads(result.stdout)
    assert stats["total"]["episodes"] == 6 and stats["total"]["elegant_episodes"] == 3
    assert stats["total"]["rewarded_frames"] == 3 * 25
    assert stats["T-0"]["failures_collision_free"] == 1 and stats["G-milk"]["task_successes"] == 3
