"""`lerobot-jiti-bench all`: every benchmark figure in one JSON file and one Markdown table set.

Runs the sampling, training, env, rollout and dataloading benchmarks (or reuses the JSON of earlier runs,
e.g. the minutes-long real-size SmolVLA runs or a GPU run from another machine) and writes `benchmarks.json`
(the runs, verbatim, in a list) and `benchmarks.md` (one table per benchmark, the machine of every run named)
so the README can point at one place. Ratios are always taken within one run; runs from different machines are
listed side by side, never divided by each other.
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Callable
from pathlib import Path

import torch

from lerobot_jiti.machine import machine_label

BENCHMARKS = ("sampling", "training", "env", "rollout", "dataloading")


def run_key(run: dict) -> tuple[str, str]:
    """What a run measures: (benchmark, base size; for sampling base-size); a measured run is skipped when a reused
    one has its key."""
    if "benchmark" not in run or run["benchmark"] not in BENCHMARKS:
        raise ValueError(
            f"not a lerobot-jiti-bench result (its 'benchmark' must be one of {', '.join(BENCHMARKS)}): "
            f"keys {sorted(run)[:8]}"
        )
    if run["benchmark"] == "sampling":  # one per base and size (runs before pi0 / pi0.5 timed the tiny SmolVLA)
        return "sampling", f"{run.get('base', 'smolvla')}-{run.get('base_size', 'tiny')}"
    if run["benchmark"] == "training" and run.get("base", "smolvla") != "smolvla":  # pi0 / pi0.5 features
        return "training", f"{run['base']}-{run['base_size']}"
    base = run.get("base_size") or ("smolvla" if "real SmolVLA" in str(run.get("base", "")) else "tiny")
    return run["benchmark"], base if run["benchmark"] in ("training", "rollout") else "-"


def load_runs(paths: list[Path]) -> list[dict]:
    """The JSON objects of earlier `lerobot-jiti-bench <command> --output FILE` runs, checked."""
    runs = []
    for path in paths:
        try:
            run = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"cannot read benchmark JSON {path}: {error}") from error
        if not isinstance(run, dict):
            raise ValueError(f"{path} holds {type(run).__name__}, not one lerobot-jiti-bench result object")
        run_key(run)
        runs.append(run | {"source": str(path)})
    return runs


def collect(runners: dict[tuple[str, str], Callable[[], dict]], reused: list[dict]) -> dict:
    """Run each benchmark of `runners` (keyed like `run_key`) that no reused run covers; the summary object."""
    covered = {run_key(run) for run in reused}
    runs = list(reused)
    for key, runner in runners.items():
        if key not in covered:
            runs.append(runner() | {"source": "measured by this lerobot-jiti-bench all"})
    runs.sort(key=lambda run: (BENCHMARKS.index(run["benchmark"]), run_key(run)[1]))
    return {
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "collector_machine": machine_label(),
        "torch": torch.__version__,
        "runs": runs,
    }


def _sampling_table(run: dict) -> list[str]:
    lines = [
        f"**Candidate sampling** ({run['model']}, {run['cameras']} cameras, {_prefix(run)}, "
        f"chunk {run['chunk_size']}, {run['flow_steps']} flow steps; {run['machine']}, "
        f"{run['torch_threads']} threads, median of {run['repeats']}):",
        "",
        "| N | naive replication (ms) | shared prefix (ms) | naive / shared |",
        "| --- | --- | --- | --- |",
    ]
    for num in sorted(run["naive_ms"], key=int):
        lines.append(f"| {num} | {run['naive_ms'][num]:.1f} | {run['shared_prefix_ms'][num]:.1f} | "
                     f"{run['naive_over_shared'][num]:.2f} |")
    lines += ["", f"Critic overhead on a non-intervening decision: {run['critic_default_chunk_ms']:.2f} ms, "
              f"{100 * run['critic_overhead_fraction_of_base_decision']:.2f} % of the base decision "
              f"({run['base_decision_ms']:.1f} ms)."]
    if "intervening_decision_ms" in run:
        lines += ["", f"An intervening N = {run['intervening_n']} decision: {run['intervening_decision_ms']:.1f} ms, "
                  f"{run['intervening_over_base_decision']:.2f} x the base decision."]
    return lines


def _prefix(run: dict) -> str:
    """The prefix size as far as the run recorded it (image tokens per camera, prefix tokens, or both)."""
    parts = []
    if "image_tokens_per_camera" in run:
        parts.append(f"{run['image_tokens_per_camera']} image tokens per camera")
    if "prefix_tokens" in run:
        parts.append(f"{run['prefix_tokens']}-token prefix")
    return ", ".join(parts)


def _training_rows(runs: list[dict]) -> list[str]:
    lines = [
        "**Critic training with and without the feature cache** (one update: forward + backward + optimizer + "
        "target update, data loading excluded):",
        "",
        "| base (random weights) | machine | batch | cached step (ms) | uncached step (ms) | speed-up |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for run in runs:
        lines.append(f"| {run['base_size']} ({run['num_parameters_base'] / 1e6:.2f} M params) | {run['machine']}, "
                     f"{run['device']} | {run['batch_size']} | {run['cached_step_ms']:.1f} | "
                     f"{run['uncached_step_ms']:.1f} | {run['cache_speedup']:.1f}x |")
    return lines


def _env_table(run: dict) -> list[str]:
    lines = [
        f"**LIBERO-Elegant env** ({run['task']}, {run['renderer']}, {run['machine']}; median step):",
        "",
        "| observation | with monitors (ms) | without (ms) | overhead (difference) | time inside the monitors |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, label in (("state", "state only"), ("pixels_256", "2 cameras, 256 px")):
        inside = run.get(f"{name}_monitor_time_fraction")  # absent from runs made before it was measured
        lines.append(f"| {label} | {run[f'{name}_step_ms_with_monitors']:.2f} | "
                     f"{run[f'{name}_step_ms_without_monitors']:.2f} | "
                     f"{100 * run[f'{name}_monitor_overhead_fraction']:+.1f} % | "
                     f"{'-' if inside is None else f'{100 * inside:.1f} %'} |")
    return lines


def _rollout_rows(runs: list[dict]) -> list[str]:
    lines = [
        "**Decision latency in lerobot-rollout's loop** (so100_sim, SyncInferenceEngine, medians):",
        "",
        "| base | machine | cameras | mode | decision (ms) | intervening / not (ms) | queued tick (ms) | mean tick (ms) "
        "| decision vs off |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for run in runs:
        cameras = " + ".join(f"{w}x{h}" for w, h in run["cameras"].values())
        for mode, figures in run["modes"].items():
            split = "–"
            if figures["decision_intervening"]["count"] and figures["decision_not_intervening"]["count"]:
                split = (f"{figures['decision_intervening']['median_ms']:.1f} / "
                         f"{figures['decision_not_intervening']['median_ms']:.1f}")
            lines.append(
                f"| {run['base']} | {run['machine']}, {run['device']} | {cameras} | {mode} (N = "
                f"{1 if mode == 'off' else run['num_candidates']}) | {figures['decision']['median_ms']:.1f} | {split} | "
                f"{figures['queued_tick']['median_ms']:.1f} | {figures['mean_tick_ms']:.1f} | "
                f"{run['decision_over_off'][mode]:.2f} |"
            )
    return lines


def _dataloading_table(run: dict) -> list[str]:
    windows = ", ".join(f"{key} x {rows}" for key, rows in run["delta_keys"].items())
    return [
        f"**Training-sample reads** ({run['dataset']}, {run['frames']} frames; rows per sample: {windows}; "
        f"{run['machine']}, median of {run['repeats']} passes over {run['samples']} random items):",
        "",
        "| LeRobot's reader (ms / sample) | lerobot-jiti-train's in-memory columns (ms / sample) | speed-up |",
        "| --- | --- | --- |",
        f"| {run['lerobot_reader_ms_per_sample']:.2f} | {run['in_memory_columns_ms_per_sample']:.3f} | "
        f"{run['speedup']:.1f}x |",
    ]


def to_markdown(summary: dict) -> str:
    """The summary's runs as Markdown tables, one section per benchmark."""
    lines = ["# lerobot-jiti benchmarks", "",
             f"Collected {summary['created']} by `lerobot-jiti-bench all` (torch {summary['torch']}). Every figure "
             "is a median of one run on the machine named beside it; ratios are within one run.", ""]
    by_benchmark: dict[str, list[dict]] = {name: [] for name in BENCHMARKS}
    for run in summary["runs"]:
        by_benchmark[run["benchmark"]].append(run)
    for run in by_benchmark["sampling"]:
        lines += _sampling_table(run) + [""]
    if by_benchmark["training"]:
        lines += _training_rows(by_benchmark["training"]) + [""]
    for run in by_benchmark["env"]:
        lines += _env_table(run) + [""]
    if by_benchmark["rollout"]:
        lines += _rollout_rows(by_benchmark["rollout"]) + [""]
    for run in by_benchmark["dataloading"]:
        lines += _dataloading_table(run) + [""]
    sources = sorted({run["source"] for run in summary["runs"]})
    lines.append("Sources: " + "; ".join(f"`{source}`" for source in sources) + ".")
    return "\n".join(lines) + "\n"


def write_summary(summary: dict, output_dir: Path) -> tuple[Path, str]:
    """Write `benchmarks.json` and `benchmarks.md` under `output_dir`; the folder and the Markdown text."""
    output_dir.mkdir(parents=True, exist_ok=True)
    markdown = to_markdown(summary)
    (output_dir / "benchmarks.json").write_text(json.dumps(summary, indent=2) + "\n")
    (output_dir / "benchmarks.md").write_text(markdown)
    return output_dir, markdown
