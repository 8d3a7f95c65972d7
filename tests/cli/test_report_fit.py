"""`lerobot-jiti-report fit`: sampled chunks against recorded ones, by hand and through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_jiti.report.cli import main as report_main
from lerobot_jiti.report.fit import JERKY_STEP_CHANGE, _errors, jerky_share
from tests.cli_calls import call_main

REPORT = str(Path(sys.executable).with_name("lerobot-jiti-report"))
REPO = Path(__file__).resolve().parents[2]
BASE = REPO / "examples" / "checkpoints" / "jiti_libero_elegant" / "base_policy"  # diffusion, trained on T-0..T-7
SAMPLE = REPO / "tests" / "fixtures" / "libero_elegant_benchmark_sample"  # one episode of each of T-0..T-7


def test_errors_by_hand_skip_padded_steps_and_split_libero_parts():
    target = np.zeros((2, 2, 7))
    target[..., 6] = 1.0  # gripper closed everywhere
    predicted = target.copy()
    predicted[0, 0, :3] = 0.3  # position off by 0.3 on one step
    predicted[0, 1, 6] = -0.5  # gripper sign wrong on one step
    predicted[1, 1] = 9.0  # a padded step: must not count
    valid = np.array([[True, True], [True, False]])
    figures = _errors(predicted, target, valid)
    assert figures["steps"] == 3
    assert figures["l1_position"] == pytest.approx(0.3 / 3)
    assert figures["l1_rotation"] == 0.0
    assert figures["l1_gripper"] == pytest.approx(1.5 / 3)
    assert figures["gripper_sign_agreement"] == pytest.approx(2 / 3)
    assert figures["l1"] == pytest.approx((0.9 + 1.5) / (3 * 7))


def test_jerky_share_by_hand_counts_chunks_whose_position_changes_fast_on_average():
    smooth = np.zeros((1, 4, 7))
    smooth[0, :, 0] = [0.0, 0.05, 0.10, 0.15]  # a steady ramp: 0.05 a step in x, 0.05 / 3 per position dimension
    jerky = np.zeros((1, 4, 7))
    jerky[0, :, :3] = [[0.0] * 3, [0.6] * 3, [0.0] * 3, [0.6] * 3]  # 0.6 a step in every position dimension
    jerky[0, :, 3:6] = 5.0  # rotation and gripper are not position: they must not count
    chunks = np.concatenate([smooth, jerky, jerky])
    valid = np.ones((3, 4), bool)
    valid[2, 1:] = False  # a chunk with one valid step has no step change: not counted
    assert jerky_share(chunks, valid) == pytest.approx(1 / 2)
    barely = np.zeros((1, 2, 7))
    barely[0, 1, :3] = JERKY_STEP_CHANGE * 1.01
    assert jerky_share(barely, np.ones((1, 2), bool)) == 1.0


def run_fit(*args: str) -> subprocess.CompletedProcess:
    """The installed script (a new process)."""
    return subprocess.run([REPORT, "fit", *args], capture_output=True, text=True, timeout=300)


def call_fit(*args: str):
    """The same command's `main` in this process (refusals, reruns: no second torch import)."""
    return call_main(report_main, "fit", *args)


def untrained_copy(base: Path, folder: Path) -> Path:
    """`base` with its weights replaced by random ones at a fresh init's scale (its processors and
    normalization statistics kept): the same network before it learned anything."""
    import shutil

    import torch
    from safetensors.torch import load_file, save_file

    shutil.copytree(base, folder)
    generator = torch.Generator().manual_seed(5)
    weights = load_file(folder / "model.safetensors")
    save_file({name: 0.02 * torch.randn(tensor.shape, generator=generator) if tensor.is_floating_point() else tensor
               for name, tensor in weights.items()}, folder / "model.safetensors")
    return folder


def test_fit_cli_a_trained_base_fits_every_task_and_an_untrained_one_does_not(tmp_path):
    output = tmp_path / "fit.json"
    untrained = untrained_copy(BASE, tmp_path / "untrained")
    args = [f"--checkpoint=base={BASE}", f"--checkpoint=untrained={untrained}", f"--dataset.root={SAMPLE}",
            "--frames=400", "--seed=3"]
    result = run_fit(*args, f"--output={output}")
    assert result.returncode == 0, result.stderr
    report = json.loads(output.read_text())
    fit, random_fit = report["checkpoints"]["base"], report["checkpoints"]["untrained"]
    assert len(fit["tasks"]) == 8 and sum(t["steps"] for t in fit["tasks"].values()) == fit["overall"]["steps"]
    floor = fit["mean_action_floor"]["l1"]
    assert fit["overall"]["l1"] < floor / 2  # trained on all 8 tasks: far closer than their mean action
    for task, figures in fit["tasks"].items():
        assert figures["l1"] < floor and figures["l1"] < random_fit["tasks"][task]["l1"] / 2, task
    assert random_fit["overall"]["l1"] > floor  # untrained: no closer than the mean action
    assert 0.0 <= fit["overall"]["gripper_sign_agreement"] <= 1.0
    assert 0.0 <= fit["jerky_chunk_share"]["sampled"] <= 1.0 and 0.0 <= fit["jerky_chunk_share"]["recorded"] <= 1.0
    assert result.stdout.endswith(output.with_suffix(".md").read_text())
    again = call_fit(*args)
    assert again.returncode == 0 and again.stdout == result.stdout  # same frames, same noise


def test_fit_cli_refuses_what_is_not_a_dataset_or_a_checkpoint(tmp_path):
    result = call_fit(f"--checkpoint=base={BASE}", f"--dataset.root={tmp_path}")
    assert result.returncode == 2 and "is not a LeRobotDataset root" in result.stderr
    result = call_fit(f"--checkpoint=base={tmp_path}", f"--dataset.root={SAMPLE}")
    assert result.returncode == 2 and "pass a checkpoint's pretrained_model folder" in result.stderr
    result = call_fit(f"--checkpoint={BASE}", f"--dataset.root={SAMPLE}")
    assert result.returncode == 2 and "--checkpoint must be NAME=DIR" in result.stderr
