"""`lerobot-jiti-train`: LeRobot's items read from in-memory columns are LeRobot's items, in every process."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lerobot.datasets.dataset_reader import DatasetReader
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from safetensors.torch import load_file

from lerobot_jiti.data import in_memory_columns
from lerobot_jiti.data.in_memory_columns import InMemoryColumnsReader

SAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "libero_elegant_sample"
BIN = Path(sys.executable).parent
DELTAS = {"observation.state": [-0.05, 0.0], "action": [t / 20 for t in range(-1, 15)]}


@pytest.fixture
def installed(monkeypatch):
    """`install()` for this test only (monkeypatch restores LeRobot's reader afterwards)."""
    monkeypatch.setattr(DatasetReader, "__init__", DatasetReader.__init__)
    in_memory_columns.install()


def _assert_same_items(reference: LeRobotDataset, candidate: LeRobotDataset) -> None:
    assert len(reference) == len(candidate)
    for index in range(0, len(reference), 7):
        expected, got = reference[index], candidate[index]
        assert expected.keys() == got.keys()
        for key, value in expected.items():
            if isinstance(value, torch.Tensor):
                assert torch.equal(value, got[key]), (index, key)
            else:
                assert value == got[key], (index, key)


@pytest.mark.parametrize("episodes", [None, [1, 2]], ids=["all_episodes", "episode_subset"])
def test_items_equal_lerobots(episodes, monkeypatch):
    """Every item (delta windows, padding flags, episode-boundary clamping, an episode subset) is unchanged."""
    reference = LeRobotDataset("local/libero_elegant_sample", root=SAMPLE, episodes=episodes, delta_timestamps=DELTAS)
    assert type(reference.reader) is DatasetReader
    monkeypatch.setattr(DatasetReader, "__init__", DatasetReader.__init__)
    in_memory_columns.install()
    candidate = LeRobotDataset("local/libero_elegant_sample", root=SAMPLE, episodes=episodes, delta_timestamps=DELTAS)
    assert type(candidate.reader) is InMemoryColumnsReader
    _assert_same_items(reference, candidate)
    assert set(candidate.reader.__dict__["_lerobot_jiti_columns"]) == set(DELTAS)


def test_reader_survives_pickling_into_spawn_workers(installed):
    """LeRobot's data-loader workers are spawned: the dataset they unpickle still reads from memory."""
    dataset = LeRobotDataset("local/libero_elegant_sample", root=SAMPLE, delta_timestamps=DELTAS)
    copy = pickle.loads(pickle.dumps(dataset))
    assert type(copy.reader) is InMemoryColumnsReader
    loader = torch.utils.data.DataLoader(dataset, batch_size=4, num_workers=1, multiprocessing_context="spawn")
    batch = next(iter(loader))
    assert batch["action"].shape == (4, 16, 7)
    assert torch.equal(batch["action"][0], dataset[0]["action"])


def test_plugin_import_leaves_lerobot_untouched():
    """Only the command installs the reader: a LeRobot process that imports the plugin reads as before."""
    code = ("import lerobot_policy_jiti; from lerobot.datasets.lerobot_dataset import LeRobotDataset; "
            f"d = LeRobotDataset('local/libero_elegant_sample', root={str(SAMPLE)!r}); print(type(d.reader).__name__)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().splitlines()[-1] == "DatasetReader"


@pytest.mark.slow
def test_lerobot_jiti_train_trains_and_resumes_a_lerobot_policy(tmp_path):
    """The command takes lerobot-train's arguments, trains with spawn workers, checkpoints and resumes."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    output = tmp_path / "base"
    common = ["--wandb.enable=false", "--log_freq=2", "--save_freq=4", "--num_workers=1", "--batch_size=8"]
    first = subprocess.run([
        str(BIN / "lerobot-jiti-train"), "--policy.type=diffusion", "--policy.device=cpu", "--policy.push_to_hub=false",
        "--policy.down_dims=[16,32]", "--policy.n_obs_steps=2", "--policy.horizon=16", "--policy.n_action_steps=8",
        "--dataset.repo_id=local/libero_elegant_sample", f"--dataset.root={SAMPLE}", f"--output_dir={output}",
        "--steps=4", *common,
    ], capture_output=True, text=True, env=env, timeout=900)
    assert first.returncode == 0, first.stderr[-4000:]
    assert "table columns read from memory" in first.stderr + first.stdout
    weights = load_file(output / "checkpoints" / "000004" / "pretrained_model" / "model.safetensors")
    assert weights and all(torch.isfinite(tensor).all() for tensor in weights.values())
    resumed = subprocess.run([
        str(BIN / "lerobot-jiti-train"),
        f"--config_path={output / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}",
        "--resume=true", "--steps=8",
    ], capture_output=True, text=True, env=env, timeout=900)
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    assert (output / "checkpoints" / "000008" / "pretrained_model" / "model.safetensors").is_file()
