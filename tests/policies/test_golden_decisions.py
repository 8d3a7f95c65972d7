"""Golden outputs: with one seed, the jiti policy's actions, critic values and choices stay what they were.

`tests/fixtures/golden_decisions.json` was recorded before the architecture step of issue 23 (the decision
split out of the policy, training data in its own object, checkpoint I/O in one module): a refactor that changes
behaviour fails here. Two bases: the tiny offline SmolVLA (shared-prefix flow-matching sampler, random critic
re-initialised from a fixed seed) and the shipped demo checkpoint (embedded diffusion base, trained critic,
calibrated tau). Both run a fixed drifting observation sequence in `full` and `jiti` mode; the shipped checkpoint
also runs one shortened LIBERO-Elegant episode in `lerobot-eval` (compared by tests/cli/test_quickstart.py).

A change that is meant to alter these numbers re-records them, and says so in its commit:
`python -m tests.policies.test_golden_decisions --write`.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "fixtures" / "golden_decisions.json"
SHIPPED = REPO / "examples" / "checkpoints" / "jiti_libero_elegant"
STEPS = 24  # two to three decisions per row, depending on the base's n_action_steps
#: CPU float32 results of one build; other BLAS builds differ in the last bits, never by this much
TOLERANCE = 1e-4


def _drifting_batches(first: dict, steps: int) -> list[dict]:
    """`steps` observations that drift from `first` (a fixed direction per key), so the critic's value changes
    between decisions and jiti's trigger has something to react to."""
    generator = torch.Generator().manual_seed(7)
    directions = {
        key: torch.randn(value.shape, generator=generator) for key, value in first.items()
        if isinstance(value, torch.Tensor) and key.startswith("observation.") and value.dtype.is_floating_point
    }
    return [
        {key: value + 0.05 * step * directions[key] if key in directions else value for key, value in first.items()}
        for step in range(steps)
    ]


def _trace(policy, batches: list[dict]) -> dict:
    """Actions (T, B, D) and each row's decision statistics over one episode."""
    policy.reset()
    actions = torch.stack([policy.select_action(dict(batch)) for batch in batches])
    statistics = policy.episode_statistics
    fields = ("steps", "q", "dq", "intervened", "chosen_index", "chosen_q")
    return {"actions": actions.tolist(), "episodes": [{field: row[field] for field in fields} for row in statistics]}


def _reinitialise_critic(policy) -> None:
    """Deterministic critic weights, independent of the order in which the policy builds its modules."""
    generator = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for _, parameter in sorted(policy.critic.named_parameters()):
            parameter.copy_(0.2 * torch.randn(parameter.shape, generator=generator))


def tiny_smolvla_traces(base: Path) -> dict:
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
    from tests.sampling.test_samplers import smolvla_batch

    batches = _drifting_batches(smolvla_batch(base), STEPS)
    traces = {}
    for mode, threshold in (("full", 0.0), ("jiti", 0.02)):
        config = JitiConfig(base_policy_path=str(base), device="cpu", push_to_hub=False, seed=0, mode=mode,
                            num_candidates=4, threshold=threshold, history_window=1, critic_errors="raise")
        policy = JitiPolicy(config)
        _reinitialise_critic(policy)
        traces[mode] = _trace(policy, batches)
    return traces


def shipped_checkpoint_traces() -> dict:
    from lerobot.configs import PreTrainedConfig

    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    generator = torch.Generator().manual_seed(11)
    first = {
        "observation.state": torch.rand(2, 8, generator=generator) * 2 - 1,
        "observation.environment_state": torch.rand(2, 51, generator=generator) * 2 - 1,
    }
    batches = _drifting_batches(first, STEPS)
    traces = {}
    for mode in ("full", "jiti"):
        config = PreTrainedConfig.from_pretrained(SHIPPED)
        config.mode, config.seed, config.critic_errors = mode, 0, "raise"
        policy = JitiPolicy.from_pretrained(SHIPPED, config=config)
        traces[mode] = _trace(policy, batches)
    return traces


def shipped_checkpoint_eval(output_dir: Path) -> dict:
    """One shortened T-0 episode of `lerobot-eval` with the shipped checkpoint, JITI on (the quickstart's lighter
    twin in tests/cli/test_quickstart.py): the env's verdict and the policy's decisions as the run logged them."""
    from lerobot.scripts.lerobot_eval import main as lerobot_eval_main

    from tests.cli_calls import call_lerobot_script

    result = call_lerobot_script(
        lerobot_eval_main, f"--policy.path={SHIPPED}", f"--policy.stats_dir={output_dir}",
        "--env.type=libero_elegant", "--env.task=libero_elegant", "--env.task_ids=[0]", "--env.obs_type=state",
        "--env.episode_length=40", f"--env.stats_dir={output_dir}", "--eval.n_episodes=1", "--eval.batch_size=1",
        "--eval.use_async_envs=false", "--seed=1000", f"--output_dir={output_dir}",
    )
    assert result.returncode == 0, result.stderr[-4000:]
    env_fields = ("task", "steps", "task_success", "elegant_success", "violations", "outcome")
    jiti_fields = ("steps", "q", "dq", "intervened", "chosen_index", "chosen_q")
    read = lambda name: [json.loads(line) for line in (output_dir / name).read_text().splitlines()]  # noqa: E731
    return {
        "env_episodes": [{field: row[field] for field in env_fields} for row in read("libero_elegant_episodes.jsonl")],
        "jiti_episodes": [{field: row[field] for field in jiti_fields} for row in read("jiti_episodes.jsonl")],
    }


def assert_same_eval(actual: dict, expected: dict) -> None:
    assert actual["env_episodes"] == expected["env_episodes"], "the env's verdicts changed"
    _assert_same({"jiti": {"actions": [], "episodes": actual["jiti_episodes"]}},
                 {"jiti": {"actions": [], "episodes": expected["jiti_episodes"]}}, "shipped checkpoint in lerobot-eval")


def golden_record() -> dict:
    """The recorded outputs (also read by the quickstart's lighter twin)."""
    return json.loads(GOLDEN.read_text())


def _assert_close(actual: list, expected: list, label: str) -> None:
    torch.testing.assert_close(torch.tensor(actual), torch.tensor(expected), atol=TOLERANCE, rtol=0, equal_nan=True,
                               msg=lambda message: f"{label}: {message}")


def _assert_same(actual: dict, expected: dict, where: str) -> None:
    for mode, trace in expected.items():
        _assert_close(actual[mode]["actions"], trace["actions"], f"{where} {mode} actions")
        for row, (got, want) in enumerate(zip(actual[mode]["episodes"], trace["episodes"], strict=True)):
            for field in ("steps", "intervened", "chosen_index"):
                assert got[field] == want[field], f"{where} {mode} row {row} {field}: {got[field]} != {want[field]}"
            for field in ("q", "dq", "chosen_q"):
                _assert_close(got[field], want[field], f"{where} {mode} row {row} {field}")


@pytest.fixture(scope="module")
def golden() -> dict:
    return golden_record()


def test_tiny_smolvla_decides_as_recorded(tiny_smolvla, golden):
    traces = tiny_smolvla_traces(tiny_smolvla)
    assert any(any(row["intervened"]) for row in traces["jiti"]["episodes"])  # the trigger fired somewhere
    assert not all(all(row["intervened"]) for row in traces["jiti"]["episodes"])  # and held somewhere
    _assert_same(traces, golden["tiny_smolvla"], "tiny SmolVLA")


def test_shipped_checkpoint_decides_as_recorded(golden):
    _assert_same(shipped_checkpoint_traces(), golden["shipped_checkpoint"], "shipped checkpoint")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"re-record {GOLDEN.relative_to(REPO)}")
    args = parser.parse_args()
    from lerobot_jiti.testing.tiny_smolvla import build_tiny_smolvla

    with tempfile.TemporaryDirectory() as folder:
        traces = {"tiny_smolvla": tiny_smolvla_traces(build_tiny_smolvla(Path(folder) / "tiny_smolvla")),
                  "shipped_checkpoint": shipped_checkpoint_traces(),
                  "shipped_checkpoint_eval": shipped_checkpoint_eval(Path(folder) / "eval")}
    if args.write:
        GOLDEN.write_text(json.dumps(traces, allow_nan=True) + "\n")
        print(f"wrote {GOLDEN}")
    else:
        golden = golden_record()
        _assert_same(traces["tiny_smolvla"], golden["tiny_smolvla"], "tiny SmolVLA")
        _assert_same(traces["shipped_checkpoint"], golden["shipped_checkpoint"], "shipped checkpoint")
        assert_same_eval(traces["shipped_checkpoint_eval"], golden["shipped_checkpoint_eval"])
        print("golden outputs unchanged")


if __name__ == "__main__":
    main()
