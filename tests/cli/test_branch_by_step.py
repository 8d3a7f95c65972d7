"""examples/reproduce/branch_by_step.py on branching JSON written by hand."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from examples.reproduce.branch_by_step import main
from lerobot_jiti.critic.branching import Branch, CandidateOutcome, Continuation


def _branch(step: int, elegant: list[list[bool]]) -> dict:
    """Candidate i continued len(elegant[i]) times, Q = i (so the critic picks the last candidate)."""
    return asdict(Branch("T-0", 1000, step, tuple(
        CandidateOutcome(i, float(i), draws[0], draws[0], 100, (), tuple(Continuation(e, e, 100, ()) for e in draws[1:]))
        for i, draws in enumerate(elegant))))


def test_rows_per_step_by_hand(tmp_path, capsys):
    """Step 8: rates (1, 0), the candidate decides (share 1), other draws pick the elegant one: 1 against random
    1/2; the critic picks the inelegant one. Step 16: rates (1/2, 1/2): nothing to choose, gain 0."""
    folder = tmp_path / "branch_data"
    folder.mkdir()
    branches = [_branch(8, [[True, True], [False, False]]), _branch(16, [[True, False], [True, False]])]
    (folder / "train_0.json").write_text(json.dumps({"branches": branches}))
    main([str(folder), "--resamples", "50", "--output", str(tmp_path / "rows.json")])
    rows = {row["group"]: row for row in json.loads((tmp_path / "rows.json").read_text())}
    assert rows["8"]["variance_share"] == pytest.approx(1.0) and rows["8"]["critic"] == 0.0
    assert (rows["8"]["other_draws"], rows["8"]["random"], rows["8"]["gain"]) == (1.0, 0.5, 0.5)
    assert rows["16"]["gain"] == 0.0 and rows["16"]["gain_low"] == rows["16"]["gain_high"] == 0.0
    assert rows["all"]["branches"] == 2 and rows["all"]["gain"] == pytest.approx(0.25)
    assert rows["8"]["base_chunk"] == 1.0 and rows["8"]["gain_over_base"] == 0.0  # the base's chunk is the elegant one
    assert rows["16"]["base_chunk"] == 0.5 and rows["16"]["gain_over_base"] == 0.0
    assert "| 8 | 1 | - | 1 | 1.00 |" in capsys.readouterr().out  # no critic inputs: no spread
    main([str(folder), "--steps", "16", "--resamples", "50", "--output", str(tmp_path / "rows16.json")])
    assert [row["group"] for row in json.loads((tmp_path / "rows16.json").read_text())] == ["16", "all"]
    with pytest.raises(SystemExit):
        main([str(folder), "--steps", "24"])
    assert "no branch of" in capsys.readouterr().err


def test_one_draw_branches_are_refused(tmp_path):
    (tmp_path / "train_0.json").write_text(json.dumps({"branches": [_branch(8, [[True], [False]])]}))
    with pytest.raises(SystemExit, match="BRANCH_REPEATS >= 2"):
        main([str(tmp_path)])


def test_rows_by_candidate_spread_read_the_critic_inputs_beside_the_json(tmp_path):
    """The branch at step 8 has candidates 0.5 apart (bin >= 0.05), the one at step 16 identical ones (< 0.001)."""
    import torch
    from safetensors.torch import save_file

    folder = tmp_path / "branch_data"
    folder.mkdir()
    branches = [_branch(8, [[True, True], [False, False]]), _branch(16, [[True, False], [True, False]])]
    (folder / "train_0.json").write_text(json.dumps({"branches": branches}))
    save_file({"T-0/1000/8/candidates": torch.tensor([[[0.0, 0.0]], [[0.5, -0.5]]]),
               "T-0/1000/16/candidates": torch.zeros(2, 1, 2)}, str(folder / "train_0.inputs.safetensors"))
    main([str(folder), "--group_by", "spread", "--resamples", "20", "--output", str(tmp_path / "rows.json")])
    rows = {row["group"]: row for row in json.loads((tmp_path / "rows.json").read_text())}
    assert list(rows) == ["< 0.001", ">= 0.05", "all"]
    assert rows[">= 0.05"]["spread_median"] == 0.5 and rows[">= 0.05"]["gain"] == 0.5
    assert rows["< 0.001"]["spread_median"] == 0.0 and rows["< 0.001"]["gain"] == 0.0
    assert rows["all"]["spread_median"] == 0.25
    (folder / "train_0.inputs.safetensors").unlink()
    with pytest.raises(SystemExit, match="needs the critic inputs"):
        main([str(folder), "--group_by", "spread"])
