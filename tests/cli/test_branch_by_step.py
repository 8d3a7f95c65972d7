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
    rows = {row["step"]: row for row in json.loads((tmp_path / "rows.json").read_text())}
    assert rows["8"]["variance_share"] == pytest.approx(1.0) and rows["8"]["critic"] == 0.0
    assert (rows["8"]["other_draws"], rows["8"]["random"], rows["8"]["gain"]) == (1.0, 0.5, 0.5)
    assert rows["16"]["gain"] == 0.0 and rows["16"]["gain_low"] == rows["16"]["gain_high"] == 0.0
    assert rows["all"]["branches"] == 2 and rows["all"]["gain"] == pytest.approx(0.25)
    assert "| 8 | 1 | 1 | 1.00 |" in capsys.readouterr().out


def test_one_draw_branches_are_refused(tmp_path):
    (tmp_path / "train_0.json").write_text(json.dumps({"branches": [_branch(8, [[True], [False]])]}))
    with pytest.raises(SystemExit, match="BRANCH_REPEATS >= 2"):
        main([str(tmp_path)])
