"""`lerobot-jiti-wrap`: a jiti checkpoint from a base (and a trained critic) without training, through the tool's
`main` (the installed script's entry point, `tests/cli/test_entry_points.py`); what it writes is loaded the way
lerobot-eval's `--policy.path` loads it."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from lerobot_jiti.wrap import main as wrap_main
from tests.cli_calls import call_main


@pytest.fixture(scope="module")
def trained_critic(tiny_smolvla, tmp_path_factory):
    """A jiti checkpoint whose critic differs from any fresh one (a bias set by hand), tau calibrated to 0.9."""
    policy = JitiPolicy(JitiConfig(base_policy_path=str(tiny_smolvla), device="cpu", push_to_hub=False, seed=0,
                                   threshold=0.9, critic_hidden_dims=(32, 32)))
    with torch.no_grad():
        policy.critic.q_heads[0][-1].bias.fill_(3.0)
    folder = tmp_path_factory.mktemp("critic") / "pretrained_model"
    policy.save_pretrained(folder)
    return folder


def test_a_trained_critic_is_wrapped_with_its_base_embedded_and_a_setting_replaced(trained_critic, tiny_smolvla,
                                                                                     tmp_path):
    result = call_main(wrap_main, f"--policy.critic_path={trained_critic}", "--policy.embed_base_policy=true",
                       "--policy.num_candidates=4", f"--output_dir={tmp_path / 'jiti'}")
    assert result.returncode == 0, result.stderr[-2000:]
    folder = tmp_path / "jiti"
    config = json.loads((folder / "config.json").read_text())
    assert config["num_candidates"] == 4 and config["threshold"] == 0.9  # replaced / kept from the critic
    assert config["critic_hidden_dims"] == [32, 32] and config["base_policy_path"] == "base_policy"
    assert (folder / "base_policy" / "model.safetensors").is_file() and (folder / "README.md").is_file()
    source, wrapped = load_file(trained_critic / "model.safetensors"), load_file(folder / "model.safetensors")
    assert source.keys() == wrapped.keys() and all(torch.equal(source[k], wrapped[k]) for k in source)
    loaded = JitiPolicy.from_pretrained(folder)
    assert loaded.config.num_candidates == 4 and float(loaded.critic.q_heads[0][-1].bias[0].detach()) == 3.0
    assert not list(tmp_path.glob(".*partial"))


def test_a_base_alone_is_wrapped_with_a_fresh_config(tiny_smolvla, tmp_path):
    result = call_main(wrap_main, f"--policy.base_policy_path={tiny_smolvla}", "--policy.mode=off",
                       f"--output_dir={tmp_path / 'off'}")
    assert result.returncode == 0, result.stderr[-2000:]
    loaded = JitiPolicy.from_pretrained(tmp_path / "off")
    assert loaded.config.mode == "off" and loaded.config.base_policy_path == str(tiny_smolvla)
    assert (tmp_path / "off" / "policy_preprocessor.json").is_file()  # the base's processors travel along


@pytest.mark.parametrize(("args", "message", "existing"), [
    (["--policy.mode=off"], "give --policy.base_policy_path (the policy to wrap)", False),
    (["--policy.base_policy_path={base}", "--policy.treshold=1"],
     "no setting --policy.treshold: did you mean --policy.threshold?", False),
    (["--policy.base_policy_path={base}", "--policy.threshold=high"], "bad --policy value", False),
    (["--policy.base_policy_path={base}", "--policy.push_to_hub=true"], "pushes nothing: upload it afterwards", False),
    (["--policy.base_policy_path={base}"], "already exists", True),
], ids=["no-base", "typo", "bad-value", "push", "existing-output"])
def test_refusals_are_one_line_and_write_nothing(args, message, existing, tiny_smolvla, tmp_path):
    out = tmp_path / "out"
    if existing:
        out.mkdir()
    result = call_main(wrap_main, *(a.format(base=tiny_smolvla) for a in args), f"--output_dir={out}")
    assert result.returncode == 2 and message in result.stderr, result.stderr[-2000:]
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert [p.name for p in tmp_path.iterdir()] == (["out"] if existing else [])
    assert not existing or list(out.iterdir()) == []
