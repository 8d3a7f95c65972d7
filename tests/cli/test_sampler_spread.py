"""examples/reproduce/sampler_spread.py on a tiny DDIM diffusion base and critic inputs written by hand."""

from __future__ import annotations

import json

import pytest
import torch

from examples.reproduce.sampler_spread import Sampler, main, parse_sampler, sample_chunks
from lerobot_jiti.lerobot_compat import diffusion_global_conditioning_dim
from lerobot_jiti.testing.tiny_policies import build_tiny_state_policy


@pytest.fixture(scope="module")
def tiny_ddim(tmp_path_factory):
    return build_tiny_state_policy("diffusion", tmp_path_factory.mktemp("tiny_ddim"), noise_scheduler_type="DDIM")


def _load(folder):
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    return DiffusionPolicy.from_pretrained(str(folder)).eval()


def _branch_folder(tmp_path, feature_dim: int, states: int = 3):
    from safetensors.torch import save_file

    folder = tmp_path / "branch_data"
    folder.mkdir()
    generator = torch.Generator().manual_seed(1)
    inputs = {}
    for index in range(states):
        inputs[f"T-0/{1000 + index}/152/features"] = torch.randn(feature_dim, generator=generator)
        inputs[f"T-0/{1000 + index}/152/candidates"] = torch.zeros(4, 8, 7)
    save_file(inputs, str(folder / "train_0.inputs.safetensors"))
    return folder


def test_ddim_at_eta_0_with_the_bases_steps_is_lerobots_own_sampling(tiny_ddim):
    """The script's decoding loop against LeRobot's `conditional_sample` on the same noise; a stochastic sampler
    differs from it."""
    base = _load(tiny_ddim)
    condition = torch.randn(2, diffusion_global_conditioning_dim(base), generator=torch.Generator().manual_seed(0))
    noise = torch.randn(2, 3, base.config.horizon, 7, generator=torch.Generator().manual_seed(2))
    ours = sample_chunks(base, condition, noise, Sampler("ddim", 0.0), torch.Generator().manual_seed(3))
    with torch.no_grad():
        lerobots = base.diffusion.conditional_sample(6, global_cond=condition.repeat_interleave(3, dim=0),
                                                     noise=noise.flatten(0, 1))
    start = base.config.n_obs_steps - 1
    expected = lerobots[:, start : start + base.config.n_action_steps].reshape(2, 3, base.config.n_action_steps, 7)
    torch.testing.assert_close(ours, expected)
    stochastic = sample_chunks(base, condition, noise, Sampler("ddim", 1.0), torch.Generator().manual_seed(3))
    assert not torch.allclose(stochastic, expected)


def test_rows_per_sampler_repeat_with_the_seed(tiny_ddim, tmp_path, capsys):
    folder = _branch_folder(tmp_path, diffusion_global_conditioning_dim(_load(tiny_ddim)))
    args = [str(tiny_ddim), str(folder), "--samplers", "ddim:0,ddim:1,ddpm:20", "--num_candidates", "4"]
    main(args + ["--output", str(tmp_path / "a.json")])
    main(args + ["--output", str(tmp_path / "b.json")])
    first = json.loads((tmp_path / "a.json").read_text())
    assert first == json.loads((tmp_path / "b.json").read_text())
    assert [row["sampler"] for row in first["rows"]] == ["ddim:0", "ddim:1", "ddpm:20"]
    assert first["recorded_median_spread"] == 0.0  # the hand-written candidates are all alike
    for row in first["rows"]:
        assert row["states"] == 3 and 0.0 < row["median_spread"] < float("inf")
    assert "| ddim:1 | 3 |" in capsys.readouterr().out


def test_bad_input_is_refused_with_what_to_pass(tiny_ddim, tmp_path, tiny_act, capsys):
    folder = _branch_folder(tmp_path, 5)
    with pytest.raises(SystemExit, match="has shape \\(5,\\), but this base's global conditioning has"):
        main([str(tiny_ddim), str(folder)])
    for text in ("ddim", "ddim:2", "euler:1", "ddpm:x"):
        with pytest.raises(SystemExit, match="a sampler is ddim:ETA"):
            parse_sampler(text)
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main([str(tiny_act), str(folder)])
    assert "is not a LeRobot diffusion checkpoint" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit, match="holds no \\*.inputs.safetensors"):
        main([str(tiny_ddim), str(empty)])
