"""Shared fixtures: tiny offline base policies built once per test session (no Hub access)."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
# What the plugin keeps in the user's data folder (the annotator's default labels) goes to a throw-away one; each
# test gets its own below (`user_data_home`), this one serves session- and module-scoped fixtures.
os.environ["LEROBOT_JITI_DATA"] = tempfile.mkdtemp(prefix="lerobot-jiti-data-")
# Likewise the cache (the critic's feature caches of the tests' datasets, in the CLIs they start too): never the
# user's ~/.cache/lerobot-jiti, where every test session left a feature cache per synthetic dataset behind. A test
# that sets LEROBOT_JITI_CACHE itself still does.
os.environ["LEROBOT_JITI_CACHE"] = tempfile.mkdtemp(prefix="lerobot-jiti-cache-")
# Under pytest-xdist the workers share the cores: each gets its share of intra-op threads (torch, MKL, OpenMP, in
# the test process and in the CLIs it starts), set before anything imports torch, so that two workers on two
# cores do not each start a thread per core.
#: the cores this process may use (CI's 2-core machine: 2)
USABLE_CORES = len(os.sched_getaffinity(0))
if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):
    _threads = str(max(1, USABLE_CORES // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))
    for _variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(_variable, _threads)

#: Unix time after which tests not yet started are skipped (set by `.ci/run` for the long run, so that it ends
#: within CI's budget: the cases it did not reach are reported as skipped, with this reason, not cut off).
DEADLINE_VARIABLE = "LEROBOT_JITI_TEST_DEADLINE"
REPRODUCE_MARKER = "reproduce"
LONG_MARKER = "long"
#: markers whose tests the default run (`python -m pytest tests`) leaves out; a `-m` expression chooses them
DESELECTED_BY_DEFAULT = (REPRODUCE_MARKER, LONG_MARKER)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", f"{REPRODUCE_MARKER}: reruns examples/reproduce/ end to end at smoke size (15 min); left out of the "
        "default run, which it would take past CI's 30 minutes; run it with `-m reproduce`"
    )
    config.addinivalue_line(
        "markers", f"{LONG_MARKER}: more cases of a check the default run already covers (other init states, drop "
        "heights, the other tasks' camera builds, `bench all`); left out of the default run, `.ci/run` runs them "
        "after it when time allows; run them with `-m long`"
    )


#: `-n auto` (pyproject's addopts) runs one pytest-xdist worker per core, at most this many: each worker holds
#: torch, LeRobot and built MuJoCo scenes (~2 GB), and most tests are single-threaded simulation or a CLI run.
MAX_WORKERS = 4


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """How many workers `-n auto` starts: the usable cores, capped by MAX_WORKERS (2 on CI's 2-core machine)."""
    return max(1, min(USABLE_CORES, MAX_WORKERS))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Deselect the reproduction-chain and long tests unless a `-m` expression chooses the tests."""
    if config.getoption("markexpr"):
        return
    kept = [item for item in items if not any(marker in item.keywords for marker in DESELECTED_BY_DEFAULT)]
    deselected = [item for item in items if item not in kept]
    if deselected:
        config.hook.pytest_deselected(items=deselected)
        items[:] = kept


def pytest_runtest_setup(item: pytest.Item) -> None:
    deadline = os.environ.get(DEADLINE_VARIABLE)
    if deadline and time.time() > float(deadline):
        pytest.skip(f"{DEADLINE_VARIABLE} passed: CI's time budget ran out before this test started")


@pytest.fixture(autouse=True)
def user_data_home(tmp_path_factory, monkeypatch) -> Path:
    """This test's own lerobot-jiti data home (`lerobot_jiti.user_dirs.data_home`), inherited by the CLIs it runs."""
    path = tmp_path_factory.mktemp("data_home")
    monkeypatch.setenv("LEROBOT_JITI_DATA", str(path))
    return path


@pytest.fixture(scope="session")
def tiny_smolvla(tmp_path_factory) -> Path:
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    return build_tiny_smolvla(tmp_path_factory.mktemp("tiny_smolvla"))


@pytest.fixture(scope="session")
def tiny_smolvla_6d(tmp_path_factory) -> Path:
    """Same as `tiny_smolvla` but with a 6-D action: a base a 7-D critic must not be loaded onto."""
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    return build_tiny_smolvla(tmp_path_factory.mktemp("tiny_smolvla_6d"), action_dim=6)


@pytest.fixture(scope="session")
def tiny_pi05(tmp_path_factory) -> Path:
    """LeRobot's pi0.5 at tiny sizes (`pi05_tiny`), LIBERO-shaped like `tiny_smolvla`: 8-D state, cameras image +
    image2 at 64 px, 7-D action, chunks of 10."""
    from lerobot_jiti.testing.tiny_pi.build import build_tiny_pi

    return build_tiny_pi(tmp_path_factory.mktemp("tiny_pi05"), kind="pi05")


@pytest.fixture(scope="session")
def tiny_pi0(tmp_path_factory) -> Path:
    """LeRobot's pi0 at tiny sizes (`pi0_tiny`), shaped like `tiny_pi05`."""
    from lerobot_jiti.testing.tiny_pi.build import build_tiny_pi

    return build_tiny_pi(tmp_path_factory.mktemp("tiny_pi0"), kind="pi0")


@pytest.fixture(scope="session")
def tiny_groot(tmp_path_factory) -> Path:
    """LeRobot's GR00T N1.7 (`groot`) over a tiny Qwen3-VL, shaped like `tiny_pi05`: 8-D state, cameras image +
    image2 at 64 px, 7-D action, chunks of 10."""
    from lerobot_jiti.testing.tiny_groot import build_tiny_groot

    return build_tiny_groot(tmp_path_factory.mktemp("tiny_groot"))


@pytest.fixture(scope="session")
def tiny_language_model(tmp_path_factory) -> Path:
    """A 2-layer, 32-wide Llama: the local stand-in for the critic's refinement language model."""
    import torch
    from transformers import LlamaConfig, LlamaModel

    config = LlamaConfig(
        hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
        num_key_value_heads=2, vocab_size=16, max_position_embeddings=64,
    )
    folder = tmp_path_factory.mktemp("tiny_lm")
    torch.manual_seed(0)
    LlamaModel(config).save_pretrained(folder)
    return folder


@pytest.fixture(scope="session")
def tiny_diffusion(tmp_path_factory) -> Path:
    from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy

    return build_tiny_state_policy("diffusion", tmp_path_factory.mktemp("tiny_diffusion"))


@pytest.fixture(scope="session")
def tiny_act(tmp_path_factory) -> Path:
    from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy

    return build_tiny_state_policy("act", tmp_path_factory.mktemp("tiny_act"))


@pytest.fixture(scope="session")
def reward_dataset(tmp_path_factory) -> Path:
    """4 episodes x 24 frames with segment rewards, features of the tiny SmolVLA (images 32 px)."""
    from lerobot_jiti.testing.synthetic_dataset import build_reward_dataset

    return build_reward_dataset(tmp_path_factory.mktemp("datasets") / "rewarded")


@pytest.fixture(scope="session")
def unrewarded_dataset(tmp_path_factory) -> Path:
    from lerobot_jiti.testing.synthetic_dataset import build_reward_dataset

    return build_reward_dataset(tmp_path_factory.mktemp("datasets") / "unrewarded", with_reward=False, num_episodes=2)
