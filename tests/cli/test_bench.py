"""`lerobot-jiti-bench <sub-command>` prints one JSON object with the figures the README quotes (no timing asserts)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_jiti.bench.cli import main as bench_main
from tests.cli_calls import call_main

BENCH = str(Path(sys.executable).with_name("lerobot-jiti-bench"))


def run_bench(tmp_path: Path, command: str, *args: str, installed: bool = False) -> dict:
    """Run one sub-command with --output and return the JSON it wrote: in this process, or with
    `installed=True` as the installed script in its own."""
    output = tmp_path / f"{command}.json"
    argv = [command, *args, "--output", str(output)]
    if installed:
        result = subprocess.run([BENCH, *argv], capture_output=True, text=True, timeout=600)
    else:
        result = call_main(bench_main, *argv)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(output.read_text())


def test_bench_sampling_prints_json(tmp_path):
    figures = run_bench(tmp_path, "sampling", "--repeats", "1", installed=True)
    assert figures["image_tokens_per_camera"] == 64 and figures["cameras"] == 2
    for key in ("naive_ms", "shared_prefix_ms", "naive_over_shared"):
        assert sorted(figures[key], key=int) == ["1", "4", "8", "16"]
        assert all(value > 0 for value in figures[key].values())
    assert 0 < figures["critic_overhead_fraction_of_base_decision"] < 1
    assert figures["intervening_n"] == 8 and figures["intervening_over_base_decision"] > 0


def test_bench_sampling_times_a_pi05_base(tmp_path):
    """pi0.5 (LeRobot's class, tiny): the shared prefix holds both cameras' 64 image tokens and the prompt."""
    figures = run_bench(tmp_path, "sampling", "--base", "pi05", "--candidates", "1,8", "--repeats", "1")
    assert figures["base"] == "pi05" and figures["base_size"] == "tiny" and "pi0.5" in figures["model"]
    assert figures["image_tokens_per_camera"] == 64 and figures["prefix_tokens"] == 2 * 64 + 64  # + 64 prompt tokens
    assert sorted(figures["naive_over_shared"], key=int) == ["1", "8"]
    assert figures["intervening_decision_ms"] > 0 and figures["base_decision_ms"] > 0


def test_bench_sampling_times_a_groot_base(tmp_path):
    """GR00T N1.7 (LeRobot's class, tiny): the backbone tokens hold both cameras' 16 merged patches and the chat
    prompt; naive is GR00T's own call on the repeated batch. Published sizes are refused."""
    figures = run_bench(tmp_path, "sampling", "--base", "groot", "--candidates", "1,8", "--repeats", "1")
    assert figures["base"] == "groot" and "GR00T N1.7" in figures["model"] and figures["flow_steps"] == 4
    assert figures["image_tokens_per_camera"] == 16 and figures["prefix_tokens"] > 2 * 16
    assert sorted(figures["naive_over_shared"], key=int) == ["1", "8"]
    assert figures["intervening_decision_ms"] > 0 and figures["base_decision_ms"] > 0
    result = call_main(bench_main, "sampling", "--base", "groot", "--size", "real")
    assert result.returncode == 2 and "--size tiny only" in result.stderr


def test_bench_training_on_pi05_features(tmp_path):
    figures = run_bench(tmp_path, "training", "--base", "pi05", "--repeats", "1", "--batch_size", "4")
    assert figures["base"] == "pi05" and "pi0.5" in figures["model"] and figures["num_frames"] == 160
    assert figures["cached_steps_per_s"] > 0 and figures["uncached_steps_per_s"] > 0
    result = call_main(bench_main, "training", "--base", "pi05", "--base_size", "smolvla")
    assert result.returncode == 2 and "tiny sizes only" in result.stderr


def test_bench_sampling_refuses_bad_candidate_counts(tmp_path):
    result = call_main(bench_main, "sampling", "--candidates", "1,x")
    assert result.returncode == 2 and "--candidates must be comma-separated counts >= 1" in result.stderr


def test_bench_training_prints_json(tmp_path):
    figures = run_bench(tmp_path, "training", "--repeats", "1", "--batch_size", "4")
    assert figures["batch_size"] == 4 and figures["num_frames"] == 160
    assert figures["cached_steps_per_s"] > 0 and figures["uncached_steps_per_s"] > 0
    assert figures["cache_speedup"] == round(figures["uncached_step_ms"] / figures["cached_step_ms"], 2)


def test_bench_env_prints_json(tmp_path):
    figures = run_bench(tmp_path, "env", "--state_steps", "5", "--pixel_steps", "2", "--repeats", "1")
    for name in ("state", "pixels_256"):
        assert figures[f"{name}_step_ms_with_monitors"] > 0 and figures[f"{name}_step_ms_without_monitors"] > 0
        assert 0 < figures[f"{name}_monitor_time_fraction"] < 1  # the monitors ran, and are part of a step
    assert figures["state_steps_per_s"] > 0


def test_bench_rollout_times_each_mode_in_the_control_loop(tmp_path):
    figures = run_bench(tmp_path, "rollout", "--decisions", "2", "--camera_size", "64x48")
    assert figures["num_candidates"] == 8 and figures["tick_budget_ms"] == pytest.approx(33.33, abs=0.01)
    modes = figures["modes"]
    assert set(modes) == {"off", "jiti", "full"}
    for mode in modes.values():
        assert mode["decision"]["count"] == 2
        assert mode["queued_tick"]["count"] == 2 * (figures["n_action_steps"] - 1)
        assert mode["decision"]["median_ms"] > 0 and isinstance(mode["decision_fits_tick"], bool)
    assert modes["off"]["intervention_rate"] == 0.0 and modes["full"]["intervention_rate"] == 1.0
    assert figures["decision_over_off"]["off"] == 1.0
    bad = call_main(bench_main, "rollout", "--camera_size", "big")
    assert bad.returncode == 2 and "--camera_size must be WIDTHxHEIGHT" in bad.stderr


def test_bench_dataloading_times_both_readers_on_a_dataset(tmp_path):
    """Per-sample reads of LeRobot's reader and of the in-memory columns, on a given dataset; bad root refused."""
    sample = Path(__file__).resolve().parents[1] / "fixtures" / "libero_elegant_sample"
    figures = run_bench(tmp_path, "dataloading", "--dataset.root", str(sample), "--samples", "20", "--repeats", "2")
    assert figures["benchmark"] == "dataloading" and figures["dataset"] == str(sample)
    assert figures["delta_keys"]["action"] == 16 and figures["delta_keys"]["observation.state"] == 2
    assert figures["samples"] == 20 and figures["frames"] > 20
    assert figures["lerobot_reader_ms_per_sample"] > 0 and figures["in_memory_columns_ms_per_sample"] > 0
    ratio = figures["lerobot_reader_ms_per_sample"] / figures["in_memory_columns_ms_per_sample"]
    assert figures["speedup"] == pytest.approx(ratio)
    bad = call_main(bench_main, "dataloading", "--dataset.root", str(tmp_path))
    assert bad.returncode == 2 and "is not a LeRobot dataset" in bad.stderr


@pytest.mark.long  # every benchmark once (2.5 min on a slow 2-core machine); each one alone is tested above
@pytest.mark.slow
def test_bench_all_collects_every_benchmark_into_json_and_markdown(tmp_path):
    """`all` measures sampling / training / env and reuses the shipped rollout runs instead of re-measuring."""
    repo = Path(__file__).resolve().parents[2]
    reused = [repo / "docs/bench/rollout_tiny_cpu.json", repo / "docs/bench/rollout_smolvla_cpu.json"]
    result = subprocess.run(
        [BENCH, "all", "--output_dir", str(tmp_path), "--repeats", "1", "--state_steps", "5", "--pixel_steps", "2",
         "--reuse", *map(str, reused)],
        capture_output=True, text=True, timeout=900,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((tmp_path / "benchmarks.json").read_text())
    runs = {(run["benchmark"], run.get("base_size") or run.get("base")): run for run in summary["runs"]}
    assert [run["benchmark"] for run in summary["runs"]] == [
        "sampling", "training", "env", "rollout", "rollout", "dataloading"]
    rollouts = [run for run in summary["runs"] if run["benchmark"] == "rollout"]
    assert {run["source"] for run in rollouts} == set(map(str, reused))
    smolvla = json.loads(reused[1].read_text())
    assert [run for run in rollouts if "real SmolVLA" in run["base"]][0]["modes"] == smolvla["modes"]
    assert runs[("training", "tiny")]["cache_speedup"] > 0
    markdown = (tmp_path / "benchmarks.md").read_text()
    for title in ("Candidate sampling", "feature cache", "LIBERO-Elegant env", "lerobot-rollout's loop",
                  "Training-sample reads"):
        assert title in markdown
    off = smolvla["modes"]["off"]["decision"]["median_ms"]
    assert f"| {off:.1f} |" in markdown  # the reused figure, verbatim
    assert markdown in result.stdout

    bad = tmp_path / "not_bench.json"
    bad.write_text('{"episodes": 3}')
    refused = subprocess.run([BENCH, "all", "--output_dir", str(tmp_path / "x"), "--reuse", str(bad)],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "not a lerobot-jiti-bench result" in refused.stderr
    assert not (tmp_path / "x").exists()
