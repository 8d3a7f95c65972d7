"""examples/reproduce/ stages 5 and 6 on a subset of the variants (VARIANTS, EVAL_DIR) and of the tasks
(EVAL_TASK_IDS), and save_progress.sh / restore_progress.sh carrying a stopped run to a fresh $WORK: on the
committed per-episode logs of the quick first look's 10-episode run (progress/eval_quick10/)."""

from __future__ import annotations

import gzip
import json
import os
import random
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
STAGES = REPO / "examples" / "reproduce"
QUICK_LOGS = STAGES / "progress" / "eval_quick10"
SUBSET = ("base", "jiti", "full")
ALL_TASKS = "0,1,2,3,4,5,6,7"  # the libero_elegant suite's task ids, as stage 5's `complete` marker names them
LOGS = ("libero_elegant_episodes", "jiti_episodes")


def _stage(name: str, tmp_path: Path, **settings: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               WORK=str(tmp_path / "work"))
    env.update(settings)
    return subprocess.run(["bash", str(STAGES / name)], capture_output=True, text=True, env=env, timeout=300)


def _completed_eval_dir(tmp_path: Path) -> Path:
    """An EVAL_DIR holding the three variants of the quick look as stage 5 leaves them (logs + `complete`)."""
    eval_dir = tmp_path / "eval_quick10"
    for variant in SUBSET:
        folder = eval_dir / variant
        folder.mkdir(parents=True)
        for log in LOGS:
            (folder / f"{log}.jsonl").write_bytes(_quick_log(variant, log))
        (folder / "complete").write_text(ALL_TASKS + "\n")
    return eval_dir


def _quick_log(variant: str, log: str) -> bytes:
    return gzip.decompress((QUICK_LOGS / f"{variant}.{log}.jsonl.gz").read_bytes())


def _evaluated_tasks(variant_dir: Path) -> dict[int, bytes]:
    """`variant_dir/tasks/<id>/` for the 8 tasks as lerobot-eval leaves them (eval_info.json, per-episode logs):
    each task gets its own lines of the quick look's log. Returns each task's episode log."""
    lines = _quick_log(variant_dir.name, "libero_elegant_episodes").splitlines(keepends=True)
    jiti_lines = _quick_log(variant_dir.name, "jiti_episodes").splitlines(keepends=True)
    per_task = {}
    for task in range(8):
        folder = variant_dir / "tasks" / str(task)
        folder.mkdir(parents=True)
        per_task[task] = b"".join(lines[task::8])
        (folder / "libero_elegant_episodes.jsonl").write_bytes(per_task[task])
        (folder / "jiti_episodes.jsonl").write_bytes(b"".join(jiti_lines[task::8]))
        (folder / "command.txt").write_text(f"lerobot-eval --env.task_ids=[{task}]")
        (folder / "eval_info.json").write_text(json.dumps({"task": task}))
    return per_task


def test_stage_5_refuses_a_variant_name_it_does_not_have(tmp_path):
    result = _stage("05_evaluate.sh", tmp_path, VARIANTS="base,jitti", EVAL_DIR=str(tmp_path / "eval"))
    assert result.returncode == 2
    assert "VARIANTS names 'jitti', which is not a stage-5 variant" in result.stderr.splitlines()[-1]
    assert not (tmp_path / "eval").exists()  # refused before any evaluation started


def test_the_critic_stages_refuse_a_critic_name_they_cannot_read(tmp_path):
    reason = ("a critic's name is segment or binary, optionally followed by _ensemble<E> (E a positive number of Q "
              "heads), then by _time (the elapsed-time input) and then by _ranked (trained on with stage 4c's branching "
              "data)")
    for name in ("segmnt", "segment_ensemble", "segment_heads10", "segment_ensemble0", "segment_time_ensemble10",
                 "segment_timed", "segment_ranked_time"):
        for stage in ("03_train_critic.sh", "03b_rank_critic.sh", "04_calibrate.sh"):
            result = _stage(stage, tmp_path, CRITICS=f"segment {name}")
            assert result.returncode == 2, (stage, name, result.stderr[-2000:])
            assert f"CRITICS names '{name}': {reason}" in result.stderr, (stage, name, result.stderr[-2000:])
    assert not (tmp_path / "work" / "critic_segmnt").exists()  # refused before lerobot-train started
    assert not (tmp_path / "work" / "critic_segment").exists()  # the valid name before it was not trained either


def test_a_critic_name_says_its_reward_scheme_q_heads_and_time_input():
    """What stage 3 passes to lerobot-train for each critic name (common.sh's readers of a name)."""
    script = (f"source {REPO / 'examples' / 'reproduce' / 'common.sh'}; for n in segment binary segment_ensemble10 "
              "segment_time binary_ensemble3_time segment_time_ranked; do echo \"$n $(critic_scheme $n) "
              "$(critic_heads $n) [$(critic_time_scale $n)] [$(critic_ranked_from $n)]\"; done")
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=300,
                            env=dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
                                     CRITIC_TIME_SCALE="300"))
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.splitlines() == [
        "segment segment 2 [] []", "binary binary 2 [] []", "segment_ensemble10 segment 10 [] []",
        "segment_time segment 2 [300] []", "binary_ensemble3_time binary 3 [300] []",
        "segment_time_ranked segment 2 [300] [segment_time]"]


def test_a_ranked_critic_needs_its_plain_critic_and_the_branching_data(tmp_path):
    result = _stage("03_train_critic.sh", tmp_path, CRITICS="segment_ranked")
    assert result.returncode == 2 and "critic segment_ranked trains on from critic segment (stage 3) with stage 4c's " \
        "branching data" in result.stderr, result.stderr[-2000:]
    assert not (tmp_path / "work" / "critic_segment_ranked").exists()
    named = _stage("05_evaluate.sh", tmp_path, VARIANTS="jiti_ranked", EVAL_DIR=str(tmp_path / "eval"))
    assert named.returncode == 2 and "jiti_ranked needs" in named.stderr and not (tmp_path / "eval").exists()
    at_rate = _stage("05_evaluate.sh", tmp_path, VARIANTS="jiti_ranked_rate50", EVAL_DIR=str(tmp_path / "eval"))
    assert at_rate.returncode == 2 and "jiti_ranked_rate50 needs" in at_rate.stderr and not (tmp_path / "eval").exists()
    (tmp_path / "work" / "jiti_segment_ranked").mkdir(parents=True)  # calibrated, but its episodes not restored
    (tmp_path / "work" / "jiti_segment_ranked" / "config.json").write_text('{"history_window": 5}')
    no_logs = _stage("05_evaluate.sh", tmp_path, VARIANTS="jiti_ranked_rate50", EVAL_DIR=str(tmp_path / "eval"))
    assert no_logs.returncode == 2 and "no calibration episodes of critic segment_ranked" in no_logs.stderr
    assert not (tmp_path / "eval").exists()


def _common(script: str, tmp_path: Path, **settings: str) -> subprocess.CompletedProcess:
    """`script` run in bash after sourcing common.sh, with WORK in tmp_path."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               WORK=str(tmp_path / "work"))
    env.update(settings)
    return subprocess.run(["bash", "-c", f"source {STAGES / 'common.sh'}; {script}"], capture_output=True, text=True,
                          env=env, timeout=300, check=False)


def test_the_branch_data_of_several_folders_reaches_the_critic_and_stage_4c_writes_one(tmp_path):
    """BRANCH_DATA_DIR as a comma-separated list: stages 3 and 4d read every folder's results of the kind asked
    for (a folder without them is named, not an error), a folder that does not exist is refused, and stage 4c,
    which writes, refuses a list before it starts."""
    one, wide = tmp_path / "work" / "branch_data", tmp_path / "work" / "branch_data_wide"
    for folder, files in ((one, ("train_0", "train_1", "heldout_0")), (wide, ("train_0",))):
        folder.mkdir(parents=True)
        for name in files:
            (folder / f"{name}.json").write_text("{}")
    result = _common("branch_data_files train; branch_data_files heldout", tmp_path,
                     BRANCH_DATA_DIR=f"{one},{wide}")
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.splitlines() == [f"{one}/train_0.json,{one}/train_1.json,{wide}/train_0.json",
                                          f"{one}/heldout_0.json"]
    assert f"no heldout branches in {wide}" in result.stderr
    missing = _common("branch_data_files train", tmp_path, BRANCH_DATA_DIR=f"{one},{tmp_path / 'typo'}")
    assert missing.returncode == 2 and f"BRANCH_DATA_DIR names {tmp_path / 'typo'}, which does not exist" in missing.stderr
    refused = _stage("04c_branch_data.sh", tmp_path, BRANCH_DATA_DIR=f"{one},{wide}")
    assert refused.returncode == 2 and "stage 4c writes one folder" in refused.stderr, refused.stderr[-2000:]
    assert not (one / "logs").exists() and not (wide / "logs").exists()


def test_a_threshold_for_another_rate_comes_from_the_critics_calibration_episodes(tmp_path):
    """rate_threshold: lerobot-jiti-calibrate's tau for the rate asked, with the calibrated checkpoint's own k,
    on the q sequences stage 4 recorded; refused with what to run when those episodes are not there."""
    from lerobot_jiti.calibration import calibrate

    work = tmp_path / "work"
    (work / "jiti_segment_ranked").mkdir(parents=True)
    (work / "jiti_segment_ranked" / "config.json").write_text(json.dumps({"history_window": 3, "threshold": 1.0}))
    absent = _common("rate_threshold segment_ranked 0.5", tmp_path)
    assert absent.returncode == 2 and "no calibration episodes of critic segment_ranked" in absent.stderr
    generator = random.Random(0)
    sequences = [[generator.gauss(4.0, 1.5) for _ in range(40)] for _ in range(6)]
    (work / "calibration" / "segment_ranked").mkdir(parents=True)
    (work / "calibration" / "segment_ranked" / "jiti_episodes.jsonl").write_text(
        "".join(json.dumps({"q": q}) + "\n" for q in sequences))
    for rate in (0.1, 0.5):
        result = _common(f"rate_threshold segment_ranked {rate}", tmp_path)
        assert result.returncode == 0, result.stderr[-2000:]
        expected = calibrate(sequences, rate, [3])["windows"][0]["threshold"]
        assert float(result.stdout) == expected
        assert expected != calibrate(sequences, rate, [5])["windows"][0]["threshold"]  # k read from the checkpoint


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


def test_a_run_over_more_tasks_joins_them_all_after_a_one_task_run(tmp_path):
    """EVAL_TASK_IDS=[0] first, then all tasks: the second run must join every task's log, not stop at the
    first run's `complete` marker (which would leave the variant with task 0's episodes only)."""
    eval_dir = tmp_path / "eval"
    per_task = _evaluated_tasks(eval_dir / "base")
    first = _stage("05_evaluate.sh", tmp_path, VARIANTS="base", EVAL_DIR=str(eval_dir), EVAL_TASK_IDS="[0]")
    assert first.returncode == 0, first.stderr[-2000:]
    assert (eval_dir / "base" / "libero_elegant_episodes.jsonl").read_bytes() == per_task[0]
    assert (eval_dir / "base" / "complete").read_text().strip() == "0"
    assert "joined tasks 0 of libero_elegant's 0,1,2,3,4,5,6,7 only (EVAL_TASK_IDS)" in first.stderr

    second = _stage("05_evaluate.sh", tmp_path, VARIANTS="base", EVAL_DIR=str(eval_dir))
    assert second.returncode == 0, second.stderr[-2000:]
    joined = (eval_dir / "base" / "libero_elegant_episodes.jsonl").read_bytes()
    assert joined == b"".join(per_task[task] for task in range(8))
    assert (eval_dir / "base" / "complete").read_text().strip() == ALL_TASKS
    assert "joined tasks" not in second.stderr


FAKE_LEROBOT_EVAL = """#!/usr/bin/env bash
# stands in for lerobot-eval: one line per call in $EVAL_CALLS, and the files stage 5 reads in --output_dir
for flag in "$@"; do case "$flag" in --output_dir=*) out="${flag#--output_dir=}" ;; esac; done
echo "$*" >> "$EVAL_CALLS"
mkdir -p "$out" && echo '{}' > "$out/eval_info.json"
echo '{"episode": 0}' > "$out/libero_elegant_episodes.jsonl" && echo '{"episode": 0}' > "$out/jiti_episodes.jsonl"
"""


def test_a_finished_task_resumes_under_its_run_key_and_is_refused_under_another(tmp_path):
    """Stage 5 through a stand-in lerobot-eval (no simulation): a finished task is not evaluated again by a run with
    the same settings, also after its `complete` marker is gone; a run with another episode count, or with the
    calibrated checkpoint's config changed under the same path, stops with exit 2, naming the folder and both keys,
    and leaves the task's episodes as they were."""
    bin_dir, calls = tmp_path / "bin", tmp_path / "calls.txt"
    bin_dir.mkdir()
    (bin_dir / "lerobot-eval").write_text(FAKE_LEROBOT_EVAL)
    (bin_dir / "lerobot-eval").chmod(0o755)
    checkpoint = tmp_path / "work" / "jiti_segment"
    checkpoint.mkdir(parents=True)
    (checkpoint / "config.json").write_text('{"threshold": 1.5}')
    eval_dir = tmp_path / "eval"
    settings = dict(VARIANTS="base", EVAL_DIR=str(eval_dir), EVAL_TASK_IDS="[0,1]", EVAL_CALLS=str(calls),
                    PATH=f"{bin_dir}{os.pathsep}{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    first = _stage("05_evaluate.sh", tmp_path, **settings)
    assert first.returncode == 0, first.stderr[-2000:]
    assert len(calls.read_text().splitlines()) == 2  # one lerobot-eval per task
    task = eval_dir / "base" / "tasks" / "1"
    assert (task / "run_key.txt").read_text().startswith("episodes=50 --policy.path=sha256:")

    (eval_dir / "base" / "complete").unlink()
    resumed = _stage("05_evaluate.sh", tmp_path, **settings)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert len(calls.read_text().splitlines()) == 2 and (eval_dir / "base" / "complete").is_file()

    episodes = (task / "libero_elegant_episodes.jsonl").read_bytes()
    for change in ("episodes", "checkpoint"):
        if change == "episodes":
            refused = _stage("05_evaluate.sh", tmp_path, **settings, EVAL_EPISODES="20")
        else:
            (checkpoint / "config.json").write_text('{"threshold": 1.6}')  # recalibrated under the same path
            refused = _stage("05_evaluate.sh", tmp_path, **settings)
        assert refused.returncode == 2, (change, refused.stderr[-2000:])
        assert f"{eval_dir / 'base' / 'tasks' / '0'} was evaluated with other settings than this run's:" in refused.stderr
        assert "  recorded: episodes=50 --policy.path=sha256:" in refused.stderr and "  this run: " in refused.stderr
        assert len(calls.read_text().splitlines()) == 2, change
        assert (task / "libero_elegant_episodes.jsonl").read_bytes() == episodes


def test_a_run_key_follows_the_checkpoints_contents_not_its_path(tmp_path):
    """eval_run_key: the same files under two paths give one key (a restored $WORK resumes); another file content
    under the same path (a recalibrated tau in config.json) or another episode count gives another."""
    first, second = tmp_path / "work_a" / "jiti_segment", tmp_path / "work_b" / "jiti_segment"
    for folder in (first, second):
        folder.mkdir(parents=True)
        (folder / "config.json").write_text('{"threshold": 1.5}')
        (folder / "model.safetensors").write_bytes(b"weights")

    def key(folder: Path, episodes: int = 50) -> str:
        script = f"source {STAGES / 'common.sh'}; eval_run_key {episodes} --policy.path={folder} --policy.mode=off"
        result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=300,
                                env=dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"))
        assert result.returncode == 0, result.stderr[-2000:]
        return result.stdout.strip()

    (first / "README.md").write_text("a model card")  # prose, not a setting
    (first / "base_policy").mkdir()
    (second / "base_policy").mkdir()
    for folder in (first, second):
        (folder / "base_policy" / "model.safetensors").write_bytes(b"base weights")
    assert key(first) == key(second)
    assert key(first).startswith("episodes=50 --policy.path=sha256:") and key(first).endswith(" --policy.mode=off")
    assert key(first, episodes=20) != key(first)
    (second / "base_policy" / "model.safetensors").write_bytes(b"another base")  # the embedded base is a setting
    assert key(first) != key(second)
    (second / "base_policy" / "model.safetensors").write_bytes(b"base weights")
    (second / "config.json").write_text('{"threshold": 1.6}')
    assert key(first) != key(second)


def test_save_then_restore_carries_evaluated_tasks_and_the_critic_to_a_fresh_work(tmp_path):
    """A stopped stage 5 saved into PROGRESS and restored into an empty $WORK: the finished tasks come back
    byte for byte (stage 5 then skips them), the calibrated checkpoint and tau.json too, and the branching data of
    every branch_data* folder (one-draw and --repeats runs); saving again from the restored $WORK keeps what only
    PROGRESS had (the critic's training log, an earlier run's task)."""
    work, progress = tmp_path / "work", tmp_path / "progress"
    per_task = _evaluated_tasks(work / "eval" / "jiti")
    unfinished = work / "eval" / "jiti" / "tasks" / "5" / "eval_info.json"
    unfinished.unlink()  # a task lerobot-eval did not finish: not kept
    (work / "eval" / "jiti" / "tasks" / "0" / "run_key.txt").write_text("episodes=50 --policy.path=sha256:00ff\n")
    jiti = work / "jiti_segment"
    jiti.mkdir(parents=True)
    (jiti / "model.safetensors").write_bytes(b"weights")
    (jiti / "config.json").write_text("{}")
    (work / "calibration" / "segment").mkdir(parents=True)
    (work / "calibration" / "segment" / "tau.json").write_text('{"tau": 1.5}')
    calibration_q = b'{"q": [4.1, 3.9, 4.5]}\n{"q": [2.0, 2.2]}\n'
    (work / "calibration" / "segment" / "jiti_episodes.jsonl").write_bytes(calibration_q)
    (progress / "critic_segment").mkdir(parents=True)
    (progress / "critic_segment" / "training_log.txt").write_text("INFO step: 2000 td_loss 4.97")
    (progress / "eval" / "full" / "tasks" / "0").mkdir(parents=True)
    (progress / "eval" / "full" / "tasks" / "0" / "eval_info.json").write_text("{}")
    branching = {}
    for folder in ("branch_data", "branch_data_r3"):
        (work / folder / "logs").mkdir(parents=True)
        (work / folder / "logs" / "train_0_1000.log").write_text("not kept")
        for suffix in (".json", ".md", ".inputs.safetensors"):
            branching[f"{folder}/train_0{suffix}"] = f"{folder} {suffix}".encode()
            (work / folder / f"train_0{suffix}").write_bytes(branching[f"{folder}/train_0{suffix}"])
    (work / "branch_data_links").mkdir()  # results without tables (e.g. gathered from other folders)
    branching["branch_data_links/train_0.json"] = b"{}"
    (work / "branch_data_links" / "train_0.json").write_bytes(b"{}")

    settings = dict(PROGRESS=str(progress), CRITICS="segment")
    saved = _stage("save_progress.sh", tmp_path, **settings)
    assert saved.returncode == 0, saved.stderr[-2000:]
    kept_tasks = sorted(int(p.name) for p in (progress / "eval" / "jiti" / "tasks").iterdir())
    assert kept_tasks == [0, 1, 2, 3, 4, 6, 7]
    assert (progress / "critic_segment" / "training_log.txt").read_text() == "INFO step: 2000 td_loss 4.97"
    assert (progress / "critic_segment" / "jiti" / "model.safetensors").read_bytes() == b"weights"
    assert {str(p.relative_to(progress)) for p in progress.glob("branch_data*/*")} == set(branching)

    fresh = tmp_path / "fresh"
    restored = _stage("restore_progress.sh", tmp_path, **settings, WORK=str(fresh))
    assert restored.returncode == 0, restored.stderr[-2000:]
    for task in kept_tasks:
        folder = fresh / "eval" / "jiti" / "tasks" / str(task)
        assert (folder / "libero_elegant_episodes.jsonl").read_bytes() == per_task[task]
        assert json.loads((folder / "eval_info.json").read_text()) == {"task": task}
    assert not (fresh / "eval" / "jiti" / "tasks" / "5").exists()
    assert (fresh / "eval" / "jiti" / "tasks" / "0" / "run_key.txt").read_text() == "episodes=50 --policy.path=sha256:00ff\n"
    assert (fresh / "eval" / "full" / "tasks" / "0" / "eval_info.json").exists()
    assert (fresh / "jiti_segment" / "model.safetensors").read_bytes() == b"weights"
    assert (fresh / "calibration" / "segment" / "tau.json").read_text() == '{"tau": 1.5}'
    assert (fresh / "calibration" / "segment" / "jiti_episodes.jsonl").read_bytes() == calibration_q
    assert {name: (fresh / name).read_bytes() for name in branching} == branching
    assert not list(fresh.rglob("*.partial"))

    again = _stage("save_progress.sh", tmp_path, **settings, WORK=str(fresh))
    assert again.returncode == 0, again.stderr[-2000:]
    assert (progress / "critic_segment" / "training_log.txt").exists()
    assert (progress / "eval" / "full" / "tasks" / "0" / "eval_info.json").exists()


def test_save_progress_leaves_out_a_calibrated_checkpoint_over_the_size_limit(tmp_path):
    """A calibrated checkpoint larger than KEEP_CHECKPOINT_MB is not copied into PROGRESS (git keeps small files
    only), with a notice naming it; its tau.json still is, and one within the limit is kept."""
    work, progress = tmp_path / "work", tmp_path / "progress"
    for name, size in (("segment", 600_000), ("segment_ensemble10", 1_400_000)):
        (work / f"jiti_{name}").mkdir(parents=True)
        (work / f"jiti_{name}" / "model.safetensors").write_bytes(b"w" * size)
        (work / "calibration" / name).mkdir(parents=True)
        (work / "calibration" / name / "tau.json").write_text('{"tau": 1.5}')
    settings = dict(PROGRESS=str(progress), CRITICS="segment segment_ensemble10", KEEP_CHECKPOINT_MB="1")
    saved = _stage("save_progress.sh", tmp_path, **settings)
    assert saved.returncode == 0, saved.stderr[-2000:]
    assert (progress / "critic_segment" / "jiti" / "model.safetensors").stat().st_size == 600_000
    assert not (progress / "critic_segment_ensemble10" / "jiti").exists()
    assert (progress / "critic_segment_ensemble10" / "tau.json").read_text() == '{"tau": 1.5}'
    assert "jiti_segment_ensemble10 is 1 MB, over KEEP_CHECKPOINT_MB=1: not kept" in saved.stderr

    refused = _stage("save_progress.sh", tmp_path, **settings | {"KEEP_CHECKPOINT_MB": "ten"})
    assert refused.returncode == 2 and "KEEP_CHECKPOINT_MB must be a whole number" in refused.stderr
