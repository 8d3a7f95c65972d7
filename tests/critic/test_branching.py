"""`lerobot-jiti-report branch`: the critic's choice among one state's candidates, checked by executing each.

The statistics by hand; then the shipped checkpoint on a shortened T-0 episode, with every env step recorded: the
copies replay the trunk exactly, copy i executes candidate i, and the verdicts are the envs' own.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from lerobot_jiti.critic import branching
from lerobot_jiti.critic.branching import Branch, CandidateOutcome, Continuation, branch_statistics
from lerobot_jiti.report.cli import main as report_main
from tests.cli_calls import call_main

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "examples" / "checkpoints" / "jiti_libero_elegant"


def _branch(task: str, q: list[float], elegant: list[bool], success: list[bool] | None = None) -> Branch:
    success = elegant if success is None else success
    return Branch(task, 0, 8, tuple(CandidateOutcome(i, value, s, e, 100, ()) for i, (value, e, s)
                                    in enumerate(zip(q, elegant, success, strict=True))))


def test_statistics_by_hand():
    branches = [
        _branch("A", [3.0, 1.0, 2.0, 0.0], [True, False, True, False]),  # Q orders them perfectly: AUC 1
        _branch("A", [0.0, 5.0, 1.0], [True, False, False], success=[True, True, True]),  # AUC 0, best is inelegant
        _branch("B", [1.0, float("nan"), 2.0], [False, True, False], success=[False, True, True]),  # NaN ranks last
        _branch("B", [1.0, 2.0], [False, False]),  # all ended alike: not in the AUC
    ]
    stats = branch_statistics(branches)
    a = stats["A"]["elegant_success"]
    assert stats["A"]["branches"] == 2 and a["mixed_branches"] == 2
    assert a["critic_choice"] == 0.5 and a["worst_choice"] == 0.5  # each right in one branch (next test)
    assert a["random_choice"] == pytest.approx((0.5 + 1 / 3) / 2) and a["oracle"] == 1.0
    # pooled over pairs: branch 1 has 2 x 2 = 4 pairs all ordered right, branch 2 has 1 x 2 = 2 pairs all wrong
    assert a["auc_within_state"] == pytest.approx(4 / 6) and a["auc_within_state_mean"] == pytest.approx(0.5)
    b = stats["B"]["elegant_success"]
    assert b["mixed_branches"] == 1 and b["auc_within_state"] == 0.0  # the elegant one had the failed (NaN) score
    assert b["critic_choice"] == 0.0 and b["oracle"] == 0.5
    assert stats["B"]["task_success"]["auc_within_state"] == pytest.approx(0.5)  # 1 vs 2 beaten by 0, NaN last
    assert stats["overall"]["branches"] == 4 and stats["overall"]["elegant_success"]["mixed_branches"] == 3
    assert stats["A"]["q_range_within_state_median"] == pytest.approx((3.0 + 5.0) / 2)  # ranges 3 and 5
    assert stats["B"]["q_range_within_state_median"] == 1.0  # the branch with a failed score is left out
    assert stats["overall"]["task_success"]["critic_choice"] == pytest.approx((1 + 1 + 1 + 0) / 4)


def test_the_within_state_auc_is_tested_against_shuffled_q():
    informative = [_branch("A", [float(i), float(i) + 0.5, 0.0, 0.1], [True, True, False, False]) for i in range(1, 9)]
    stats = branch_statistics(informative)["A"]["elegant_success"]
    assert stats["auc_within_state"] == 1.0 and stats["auc_within_state_p"] < 0.01  # 8 branches all ordered right
    rng = np.random.default_rng(1)
    noise = [_branch("A", list(rng.normal(size=6)), [True, False, True, False, False, True]) for _ in range(8)]
    stats = branch_statistics(noise)["A"]["elegant_success"]
    assert stats["auc_within_state_p"] > 0.05  # Q unrelated to the outcome
    assert branch_statistics(noise)["A"]["elegant_success"]["auc_within_state_p"] == stats["auc_within_state_p"]
    one = branch_statistics([_branch("A", [1.0, 0.0], [True, False])])["A"]["elegant_success"]
    assert one["auc_within_state"] == 1.0 and one["auc_within_state_p"] == 1.0  # one pair: any order as likely


def test_the_permutation_statistic_is_the_reported_auc_when_scores_failed():
    """Two failed scores (NaN, ranked last as -inf) tie as in `ranking.auc`, in the observed statistic the
    permutation p is computed on as in the reported within-state AUC."""
    failed = [_branch("A", [float("nan"), float("nan"), 1.0, 0.0], [True, False, True, False]) for _ in range(3)]
    figures = branch_statistics(failed)["A"]["elegant_success"]
    ended = np.array([1, 0, 1, 0])
    mixed = [(np.array([-np.inf, -np.inf, 1.0, 0.0]), branching._pair_weights(ended, 1 - ended))] * 3
    rows = [np.arange(4 * b, 4 * b + 4) for b in range(3)]
    observed = branching._pooled_auc(np.concatenate([q for q, _ in mixed])[None], [w for _, w in mixed], rows)[0]
    assert observed == pytest.approx(figures["auc_within_state"]) == pytest.approx((0.5 + 0 + 1 + 1) / 4)


def test_worst_and_best_follow_the_policy_selection_rule():
    """Branch 1 of the hand example: best = index 0 (elegant), worst = index 3 (inelegant); branch 2: best =
    index 1 (inelegant), worst = index 0 (elegant). So both rules average 0.5 there, as asserted above."""
    stats = branch_statistics([_branch("A", [3.0, 1.0, 2.0, 0.0], [True, False, True, False])])["A"]["elegant_success"]
    assert (stats["critic_choice"], stats["worst_choice"]) == (1.0, 0.0)
    stats = branch_statistics([_branch("A", [0.0, 5.0, 1.0], [True, False, False])])["A"]["elegant_success"]
    assert (stats["critic_choice"], stats["worst_choice"]) == (0.0, 1.0)


def _rated(q: list[float], elegant: list[list[bool]]) -> Branch:
    """A branch whose candidate i has Q q[i] and was continued len(elegant[i]) times, elegant[i][r] in draw r."""
    return Branch("A", 0, 8, tuple(
        CandidateOutcome(i, value, draws[0], draws[0], 100, (), tuple(Continuation(e, e, 100, ()) for e in draws[1:]))
        for i, (value, draws) in enumerate(zip(q, elegant, strict=True))))


def test_statistics_of_candidates_continued_several_times_by_hand():
    """Two draws per candidate, elegant 2, 1 and 0 times: every (elegant draw of i, inelegant draw of j != i) pair
    counts once, so w_01 = 2 x 1, w_02 = 2 x 2, w_12 = 1 x 2, and the rule rates are rates of draws."""
    draws = [[True, True], [True, False], [False, False]]
    stats = branch_statistics([_rated([1.0, 2.0, 0.0], draws)])["A"]["elegant_success"]
    assert stats["auc_within_state"] == pytest.approx((0 + 4 + 2) / 8)  # only 0 < 1 is ordered wrong
    assert stats["auc_within_state_mean"] == pytest.approx(6 / 8) and stats["mixed_branches"] == 1
    assert (stats["critic_choice"], stats["random_choice"], stats["worst_choice"], stats["oracle"]) == (
        0.5, pytest.approx(0.5), 0.0, 1.0)
    assert stats["base_chunk"] == 1.0  # candidate 0, the base's own chunk: elegant in both draws
    perfect = branch_statistics([_rated([3.0, 2.0, 1.0], draws)])["A"]["elegant_success"]
    assert perfect["auc_within_state"] == 1.0
    # every candidate elegant in one of two draws: pairs both ways, so any Q scores 1/2 (a candidate's own
    # draws are never paired: they share its Q)
    alike = branch_statistics([_rated([3.0, 2.0, 1.0], [[True, False]] * 3)])["A"]["elegant_success"]
    assert alike["auc_within_state"] == 0.5 and alike["mixed_branches"] == 1
    # one draw each is the plain within-state AUC, and there are no other draws to predict one from
    one = branch_statistics([_rated([3.0, 1.0, 2.0], [[True], [True], [False]])])["A"]["elegant_success"]
    assert one["auc_within_state"] == pytest.approx(0.5) and "auc_of_other_draws" not in one


def test_the_auc_of_other_draws_by_hand():
    """Draw 0 ended (1, 0, 1), scored by the other draw (1, 0, 0): A > B right, C = B a tie; draw 1 ended
    (1, 0, 0), scored (1, 0, 1): A > B right, A = C a tie. Whatever Q says: (1.5 + 1.5) / 4."""
    for q in ([0.0, 1.0, 2.0], [2.0, 1.0, 0.0]):
        stats = branch_statistics([_rated(q, [[True, True], [False, False], [True, False]])])["A"]
        assert stats["elegant_success"]["auc_of_other_draws"] == pytest.approx(0.75)
    assert stats["task_success"]["auc_of_other_draws"] == pytest.approx(0.75)  # _rated: elegant = success
    assert branching._auc_of_other_draws([_rated([0.0, 1.0], [[True, True], [True, True]])], "elegant_success") is None


def test_the_choice_by_other_draws_by_hand():
    """Draw 0 ended (1, 0, 1); by the other draw (1, 0, 0) A is chosen: 1. Draw 1 ended (1, 0, 0); by the other
    draw (1, 0, 1) A and C tie: (1 + 0) / 2. Whatever Q says: (1 + 1/2) / 2 = 3/4, against random's 1/2."""
    for q in ([0.0, 1.0, 2.0], [2.0, 1.0, 0.0]):
        stats = branch_statistics([_rated(q, [[True, True], [False, False], [True, False]])])["A"]["elegant_success"]
        assert stats["other_draws_choice"] == pytest.approx(0.75) and stats["random_choice"] == pytest.approx(0.5)
    # a candidate's draws that all agree with every other's: nothing to choose, the rate is the common one
    alike = [_rated([0.0, 1.0], [[True, False], [True, False]])]
    assert branching.other_draws_choice(alike, "elegant_success") == pytest.approx(0.5)
    assert branching.other_draws_choice([_rated([0.0, 1.0], [[True], [False]])], "elegant_success") is None
    one = branch_statistics([_rated([0.0, 1.0], [[True], [False]])])["A"]["elegant_success"]
    assert "other_draws_choice" not in one


def test_the_candidate_variance_share_by_hand():
    """Rates (1, 0) from two draws each: no draw noise (m = 0), the candidate decides everything (share 1). Rates
    (1/2, 1/2): noise m = 0.25 x 2 = 0.5, chances v = 0 - 0.5 / 2 = -0.25, share -0.25 / 0.25 = -1 (noise only,
    and a few draws estimate it roughly). Rates (1, 1/2, 0) of two draws: m = (1/3 x 1/4) x 2 = 1/6,
    v = 1/4 - 1/12 = 1/6: half."""
    decided = branch_statistics([_rated([0.0, 1.0], [[True, True], [False, False]])])["A"]["elegant_success"]
    assert decided["candidate_variance_share"] == pytest.approx(1.0)
    noise = branch_statistics([_rated([0.0, 1.0], [[True, False], [False, True]])])["A"]["elegant_success"]
    assert noise["candidate_variance_share"] == pytest.approx(-1.0)
    half = branch_statistics([_rated([0.0, 1.0, 2.0], [[True, True], [True, False], [False, False]])])["A"]
    assert half["elegant_success"]["candidate_variance_share"] == pytest.approx(0.5)
    assert branching._candidate_variance_share([_rated([0.0, 1.0], [[True], [False]])], "elegant_success") is None


@pytest.fixture
def recorded_steps(monkeypatch):
    """Every LIBERO-Elegant env step as (env object id, step index, action), and each branch's candidates."""
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    steps: list[tuple[int, int, np.ndarray]] = []
    step = LiberoElegantEnv.step

    def recording_step(self, action):
        steps.append((id(self), self._steps, np.array(action)))
        return step(self, action)

    monkeypatch.setattr(LiberoElegantEnv, "step", recording_step)
    candidates: list[np.ndarray] = []
    run_branch = branching._run_branch

    def recording_branch(episode, init_state, base, preprocessor, postprocessor, trunk_actions, trunk_observation,
                         proposed):
        candidates.append(episode.env_actions(proposed.reshape(-1, proposed.shape[-1]), postprocessor)
                          .reshape(*proposed.shape[:2], -1))
        recording_branch.episode = episode
        return run_branch(episode, init_state, base, preprocessor, postprocessor, trunk_actions, trunk_observation,
                          proposed)

    monkeypatch.setattr(branching, "_run_branch", recording_branch)
    return steps, candidates, recording_branch


def test_cli_copies_replay_the_trunk_execute_one_candidate_each_and_report_the_envs_verdicts(tmp_path, recorded_steps):
    steps, candidates, spy = recorded_steps
    output = tmp_path / "branch.json"
    result = call_main(report_main, "branch", f"--policy.path={SHIPPED}", "--env.task_ids=0", "--init_states=0",
                       "--branch_steps=16", "--num_candidates=3", "--env.episode_length=40", f"--output={output}")
    assert result.returncode == 0, result.stderr
    report = json.loads(output.read_text())
    assert report["candidates"] == 3 and len(report["branches"]) == 1 and report["trunks"] == [["T-0", 0]]
    branch = report["branches"][0]
    assert (branch["task"], branch["init_state"], branch["step"]) == ("T-0", 0, 16)
    copies = [id(env) for env in spy.episode.envs]
    by_copy = {copy: [action for env, _, action in steps if env == copy] for copy in copies}
    trunk_env = next(env for env, _, _ in steps if env not in copies)
    trunk = [action for env, _, action in steps if env == trunk_env]
    assert len(trunk) == 16  # the trunk stops at the branch step
    chunk = candidates[0].shape[1]
    for i, copy in enumerate(copies):
        actions = by_copy[copy]
        assert len(actions) == 40  # every copy ran to the shortened episode's end, trunk included
        np.testing.assert_array_equal(np.stack(actions[:16]), np.stack(trunk))  # the trunk, replayed exactly
        np.testing.assert_allclose(np.stack(actions[16:16 + chunk]), candidates[0][i], atol=1e-6)
    assert not np.allclose(np.stack(by_copy[copies[0]][16:24]), np.stack(by_copy[copies[1]][16:24]))
    for outcome in branch["outcomes"]:
        assert outcome["steps"] == 40 and not outcome["task_success"]  # 40 steps do not finish T-0
        assert outcome["elegant_success"] is False and math.isfinite(outcome["q"])
    assert [o["q"] for o in branch["outcomes"]] != [branch["outcomes"][0]["q"]] * 3  # scored one by one
    assert report["statistics"]["T-0"]["task_success"]["critic_choice"] == 0.0
    assert "| T-0 | 1 |" in result.stdout and result.stdout.endswith(output.with_suffix(".md").read_text())
    output.with_suffix(".md").unlink()
    again = call_main(report_main, "branch", f"--policy.path={SHIPPED}", "--env.task_ids=0", "--init_states=0",
                      "--branch_steps=16", "--num_candidates=3", "--env.episode_length=40", f"--output={output}")
    assert again.returncode == 0 and json.loads(output.read_text()) == report  # nothing left to run: rewritten alike
    assert output.with_suffix(".md").is_file()


def test_cli_repeats_continue_every_candidate_again_from_the_same_state(tmp_path, recorded_steps):
    """--repeats 2: the copies replay the trunk and execute the same candidates twice, the base's continuation
    differs between the draws (its noise is drawn afresh), each candidate records both draws, and rescoring keeps
    them."""
    steps, candidates, spy = recorded_steps
    output = tmp_path / "branch.json"
    flags = [f"--policy.path={SHIPPED}", "--init_states=0", "--branch_steps=16", "--num_candidates=2",
             "--env.episode_length=40", f"--output={output}"]
    result = call_main(report_main, "branch", *flags, "--repeats=2")
    assert result.returncode == 0, result.stderr
    assert len(candidates) == 2  # one branch, continued twice
    np.testing.assert_array_equal(candidates[0], candidates[1])
    report = json.loads(output.read_text())
    assert report["settings"]["repeats"] == 2 and "each continued 2 times" in result.stdout
    overall = report["statistics"]["overall"]["elegant_success"]  # the figures only repeated branches have
    assert {"auc_of_other_draws", "other_draws_choice", "candidate_variance_share"} <= overall.keys()
    assert 0.0 <= overall["other_draws_choice"] <= 1.0
    assert "Rate of the candidate with the best rate over its other draws" in result.stdout
    chunk = candidates[0].shape[1]
    for i, copy in enumerate(id(env) for env in spy.episode.envs):
        actions = np.stack([action for env, _, action in steps if env == copy])
        assert len(actions) == 80  # two whole episodes of 40 steps on this copy
        first, second = actions[:40], actions[40:]
        np.testing.assert_array_equal(first[:16 + chunk], second[:16 + chunk])  # trunk and candidate, both times
        assert not np.allclose(first[16 + chunk:], second[16 + chunk:])  # the base's continuation, drawn afresh
        outcome = report["branches"][0]["outcomes"][i]
        assert len(outcome["repeats"]) == 1 and outcome["repeats"][0]["steps"] == 40
    one_draw = call_main(report_main, "branch", *flags)
    assert one_draw.returncode == 2 and "holds a branching run with other settings" in one_draw.stderr
    rescored = tmp_path / "rescored.json"
    again = call_main(report_main, "branch", f"--policy.path={SHIPPED}", f"--rescore={output}", f"--output={rescored}")
    assert again.returncode == 0, again.stderr
    assert [o["repeats"] for o in json.loads(rescored.read_text())["branches"][0]["outcomes"]] == [
        o["repeats"] for o in report["branches"][0]["outcomes"]]


def test_cli_continues_after_the_trunks_its_output_holds_and_refuses_other_settings(tmp_path, monkeypatch):
    trunks = []
    run_trunk = branching._run_trunk

    def counting(trunk, init_state, *args):
        trunks.append(init_state)
        return run_trunk(trunk, init_state, *args)

    monkeypatch.setattr(branching, "_run_trunk", counting)
    output = tmp_path / "branch.json"
    flags = [f"--policy.path={SHIPPED}", "--branch_steps=8", "--num_candidates=2", "--env.episode_length=16",
             f"--output={output}"]
    first = call_main(report_main, "branch", *flags, "--init_states=0")
    assert first.returncode == 0, first.stderr
    again = call_main(report_main, "branch", *flags, "--init_states=0-1")  # a stopped run, started again wider
    assert again.returncode == 0, again.stderr
    assert trunks == [0, 1]  # init state 0 was not run twice
    report = json.loads(output.read_text())
    assert report["trunks"] == [["T-0", 0], ["T-0", 1]] and [b["init_state"] for b in report["branches"]] == [0, 1]
    assert report["statistics"]["overall"]["branches"] == 2
    other = call_main(report_main, "branch", *flags[:-1], "--seed=7", f"--output={output}")
    assert other.returncode == 2 and "holds a branching run with other settings" in other.stderr
    assert json.loads(output.read_text()) == report  # left as it was
    moved = tmp_path / "moved"  # the same checkpoint in another folder (a restored $WORK): the run continues
    shutil.copytree(SHIPPED, moved)
    here = call_main(report_main, "branch", f"--policy.path={moved}", *flags[1:], "--init_states=0-1")
    assert here.returncode == 0, here.stderr
    assert trunks == [0, 1] and json.loads(output.read_text())["trunks"] == report["trunks"]
    (moved / "model.safetensors").write_bytes(b"other critic weights")
    retrained = call_main(report_main, "branch", f"--policy.path={moved}", *flags[1:], "--init_states=0-1")
    assert retrained.returncode == 2 and "was branched with other weights (critic or base)" in retrained.stderr


def test_a_trunk_that_does_not_replay_is_refused(tmp_path, monkeypatch):
    run_branch = branching._run_branch

    def perturbed(episode, init_state, base, preprocessor, postprocessor, trunk_actions, trunk_observation, proposed):
        trunk_actions = [action + 0.01 for action in trunk_actions]  # not the trunk's actions any more
        return run_branch(episode, init_state, base, preprocessor, postprocessor, trunk_actions, trunk_observation,
                          proposed)

    monkeypatch.setattr(branching, "_run_branch", perturbed)
    with pytest.raises(RuntimeError, match="did not reproduce its state"):
        branching.run_branching(SHIPPED, "libero_elegant", [0], [0], [8], num_candidates=2, episode_length=16)


@pytest.mark.parametrize(("flags", "message"), [
    (["--branch_steps=12"], "not decision steps of this checkpoint: it decides every 8 env steps"),
    (["--init_states=a-b"], "--init_states must list integers"),
    (["--env.task=libero_nothing"], "unknown LIBERO-Elegant suite --env.task='libero_nothing'"),
    (["--env.task_ids=9"], "unknown task id(s) [9] for --env.task=libero_elegant; valid --env.task_ids: 0=T-0"),
    (["--num_candidates=1"], "--num_candidates must be at least 2"),
    (["--repeats=0"], "--repeats must be at least 1"),
    (["--candidate_noise_scale=0"], "--policy.candidate_noise_scale must be a positive, finite multiple"),
])
def test_cli_refuses_bad_settings_with_the_reason(flags, message):
    result = call_main(report_main, "branch", f"--policy.path={SHIPPED}", *flags)
    assert result.returncode == 2 and message in result.stderr, result.stderr


def test_cli_candidate_noise_scale_branches_at_the_same_states_with_wider_candidates(tmp_path):
    """--candidate_noise_scale: the trunk, the critic's state input and candidate 0 (the base's chunk) are those of
    a run without it, the other candidates differ and stray farther from candidate 0; the setting is recorded and
    a run with another scale is not continued in the same output."""
    from safetensors.torch import load_file

    flags = [f"--policy.path={SHIPPED}", "--init_states=0", "--branch_steps=16", "--num_candidates=4",
             "--env.episode_length=24"]
    plain, wide = tmp_path / "plain.json", tmp_path / "wide.json"
    assert call_main(report_main, "branch", *flags, f"--output={plain}").returncode == 0
    result = call_main(report_main, "branch", *flags, "--candidate_noise_scale=3", f"--output={wide}")
    assert result.returncode == 0, result.stderr
    assert json.loads(wide.read_text())["settings"]["candidate_noise_scale"] == 3.0
    assert "candidates 1-3 from 3.0 times the base's noise" in result.stdout
    plain_inputs, wide_inputs = (load_file(branching.branch_inputs_path(path)) for path in (plain, wide))
    key = branching.branch_key("T-0", 0, 16)
    np.testing.assert_array_equal(wide_inputs[f"{key}/features"], plain_inputs[f"{key}/features"])
    plain_candidates, wide_candidates = plain_inputs[f"{key}/candidates"], wide_inputs[f"{key}/candidates"]
    np.testing.assert_array_equal(wide_candidates[0], plain_candidates[0])
    spread = lambda chunks: float((chunks[1:] - chunks[0]).abs().mean())  # noqa: E731
    assert spread(wide_candidates) > spread(plain_candidates)
    other = call_main(report_main, "branch", *flags, "--candidate_noise_scale=2", f"--output={wide}")
    assert other.returncode == 2 and "holds a branching run with other settings" in other.stderr


def test_cli_records_the_critic_inputs_and_rescoring_them_gives_the_recorded_q(tmp_path):
    """On layouts of their own (--env.init_states=false) the branches keep what their candidates were scored from,
    and `--rescore` with the same checkpoint reproduces every recorded Q from those inputs alone."""
    from safetensors.torch import load_file

    output = tmp_path / "branch.json"
    result = call_main(report_main, "branch", f"--policy.path={SHIPPED}", "--init_states=1000", "--env.init_states=false",
                       "--branch_steps=16", "--num_candidates=3", "--env.episode_length=24", f"--output={output}")
    assert result.returncode == 0, result.stderr
    report = json.loads(output.read_text())
    assert report["settings"]["fixed_layouts"] is False
    assert report["base_fingerprint"] == branching.base_fingerprint(SHIPPED)
    inputs = load_file(branching.branch_inputs_path(output))
    assert inputs["T-0/1000/16/features"].shape == (118,) and inputs["T-0/1000/16/candidates"].shape == (3, 8, 7)
    rescored = tmp_path / "rescored.json"
    again = call_main(report_main, "branch", f"--policy.path={SHIPPED}", f"--rescore={output}", f"--output={rescored}")
    assert again.returncode == 0, again.stderr
    recorded, scored = report["branches"][0]["outcomes"], json.loads(rescored.read_text())["branches"][0]["outcomes"]
    assert [o["q"] for o in scored] == pytest.approx([o["q"] for o in recorded], abs=1e-6)
    assert [(o["task_success"], o["elegant_success"]) for o in scored] == [
        (o["task_success"], o["elegant_success"]) for o in recorded]
    typed = call_main(report_main, "branch", f"--policy.path={SHIPPED}", f"--rescore={output}", "--seed=3")
    assert typed.returncode == 2 and "so --seed would be silently ignored" in typed.stderr
    other_run = tmp_path / "other.json"  # the same branches, as if run with another seed
    other_run.write_text(json.dumps(dict(report, settings=dict(report["settings"], seed=7))))
    branching.branch_inputs_path(other_run).write_bytes(branching.branch_inputs_path(output).read_bytes())
    mixed = call_main(report_main, "branch", f"--policy.path={SHIPPED}", f"--rescore={output},{other_run}")
    assert mixed.returncode == 2 and "was branched with other settings" in mixed.stderr
    report["base_fingerprint"] = "0" * 64
    output.write_text(json.dumps(report))
    other = call_main(report_main, "branch", f"--policy.path={SHIPPED}", f"--rescore={output}")
    assert other.returncode == 2 and "was branched over another base" in other.stderr


def test_layouts_of_their_own_are_reproducible_and_not_libero_s_fixed_ones():
    """`fixed_layouts=False` lays init state i out from its own seed: every copy of i alike (the replay needs
    it), another i elsewhere, and not LIBERO's fixed init state i."""
    from lerobot_jiti.envs.libero_elegant.configuration import LiberoElegantEnvConfig

    def first_observation(init_states: bool, init_state: int) -> np.ndarray:
        config = LiberoElegantEnvConfig(task="libero_elegant", obs_type="state", init_states=init_states)
        episode = branching._Episode(config, "T-0", 1, (None, None))
        try:
            episode.reset(init_state)
            return episode.raw[0]["environment_state"].copy()
        finally:
            episode.close()

    own = first_observation(False, 1000)
    np.testing.assert_array_equal(own, first_observation(False, 1000))
    assert not np.allclose(own, first_observation(False, 1001))
    assert not np.allclose(first_observation(False, 0), first_observation(True, 0))
