"""JitiPolicy: decisions, safety fallbacks, save/load, and clear errors for bad settings."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig, JitiSettingsError
from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy
from lerobot_jiti.sampling.noise_streams import EpisodeNoiseStreams
from tests.sampling.test_samplers import smolvla_batch


def make_policy(base, **overrides) -> JitiPolicy:
    # a critic fault fails the test instead of passing for the base (the fall-back has its own test)
    settings = dict(base_policy_path=str(base), device="cpu", push_to_hub=False, seed=0, critic_errors="raise")
    settings.update(overrides)
    return JitiPolicy(JitiConfig(**settings))


def run_decisions(policy: JitiPolicy, batch: dict, steps: int) -> torch.Tensor:
    policy.reset()
    return torch.stack([policy.select_action(dict(batch)) for _ in range(steps)])


def test_queue_semantics_and_statistics(tiny_smolvla):
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=4)
    batch = smolvla_batch(tiny_smolvla)
    actions = run_decisions(policy, batch, 25)  # n_action_steps = 10 -> decisions at steps 0, 10, 20
    assert actions.shape == (25, 2, 7)
    stats = policy.episode_statistics
    assert [s["steps"] for s in stats] == [[0, 10, 20]] * 2
    assert all(s["interventions"] == 3 and s["decisions"] == 3 for s in stats)
    assert all(0 <= i < 4 for s in stats for i in s["chosen_index"])
    assert all(len(s["decision_ms"]) == 3 and min(s["decision_ms"]) > 0 for s in stats)  # timed decisions


def test_full_mode_executes_the_best_scored_candidate(tiny_smolvla):
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=6)
    batch = smolvla_batch(tiny_smolvla)
    chunk = policy.predict_action_chunk(dict(batch))
    candidates, scores = policy.last_decision.candidates, policy.last_decision.scores
    assert candidates.shape == (2, 6, 10, 7) and scores.shape == (2, 6)
    encoding = policy.sampler.encode(batch)
    torch.testing.assert_close(scores, policy.critic.score(encoding.features, candidates))
    best = scores.argmax(dim=1)
    assert [s["chosen_index"][0] for s in policy.episode_statistics] == best.tolist()
    torch.testing.assert_close(chunk, candidates[torch.arange(2), best])


def test_default_chunk_is_paired_across_modes(tiny_smolvla):
    """With one seed, every decision's default chunk is the same in off, full and jiti mode."""
    batch = smolvla_batch(tiny_smolvla)
    defaults = []
    for settings in (dict(mode="off", num_candidates=1), dict(mode="full", num_candidates=5), dict(mode="jiti")):
        policy = make_policy(tiny_smolvla, **settings)
        policy.reset()
        per_decision = []
        for _ in range(3):
            policy.predict_action_chunk(dict(batch))
            per_decision.append(policy.last_decision.candidates[:, 0])
        defaults.append(torch.stack(per_decision))
    torch.testing.assert_close(defaults[0], defaults[1])
    torch.testing.assert_close(defaults[0], defaults[2])


def test_candidate_noise_scale_widens_the_other_candidates_noise_and_keeps_the_base_chunk(tiny_smolvla):
    """--policy.candidate_noise_scale multiplies the noise of candidates 1..N-1 after it is drawn: the same noise,
    spread wider, while the base's own chunk (candidate 0) and its noise stay as they are."""
    batch = smolvla_batch(tiny_smolvla)
    runs = []
    for scale in (1.0, 2.5):
        policy = make_policy(tiny_smolvla, mode="full", num_candidates=4, candidate_noise_scale=scale)
        decoded = []
        decode, decode_default = policy.sampler.decode, policy.sampler.decode_default
        policy.sampler.decode = lambda encoding, noise: decoded.append(("others", noise)) or decode(encoding, noise)
        policy.sampler.decode_default = (lambda encoding, noise: decoded.append(("default", noise))
                                         or decode_default(encoding, noise))
        policy.reset()
        policy.predict_action_chunk(dict(batch))
        runs.append((dict(decoded), policy.last_decision.candidates))
    (plain, plain_candidates), (wide, wide_candidates) = runs
    torch.testing.assert_close(wide["default"], plain["default"], rtol=0, atol=0)
    torch.testing.assert_close(wide["others"], 2.5 * plain["others"], rtol=0, atol=0)
    torch.testing.assert_close(wide_candidates[:, 0], plain_candidates[:, 0], rtol=0, atol=0)
    assert not torch.allclose(wide_candidates[:, 1:], plain_candidates[:, 1:])


def test_the_model_card_names_a_candidate_noise_scale_that_is_not_the_bases_own():
    from lerobot_jiti.policies.jiti.model_card import build_model_card

    cards = [build_model_card(JitiConfig(base_policy_path="x", device="cpu", candidate_noise_scale=scale), None, None,
                              None, None).content for scale in (1.0, 1.5)]
    assert "times the base's noise" not in cards[0]
    assert "candidates 1..N-1 from 1.5 times the base's noise" in cards[1]


def test_the_model_card_names_the_softmax_rules_temperature():
    from lerobot_jiti.policies.jiti.model_card import build_model_card

    cards = [build_model_card(JitiConfig(base_policy_path="x", device="cpu", selection=rule,
                                         selection_temperature=0.03), None, None, None, None).content
             for rule in ("best", "softmax")]
    assert "selection `best`, sampler" in cards[0]
    assert "selection `softmax` (beta = 0.03), sampler" in cards[1]


def test_the_model_card_names_the_medoid_default_and_its_discrete_dims():
    from lerobot_jiti.policies.jiti.model_card import build_model_card

    config = JitiConfig(base_policy_path="x", device="cpu", default_chunk="medoid", medoid_discrete_dims=[6])
    card = build_model_card(config, None, None, None, None).content
    assert ("selection `best`, the medoid of the N where JITI does not intervene, the medoid keeping the base's own "
            "choice on action dims [6], sampler") in card
    config.trigger_on_discrete_split = True
    card = build_model_card(config, None, None, None, None).content
    assert "choice on action dims [6], also intervening where the candidates disagree on those dims, sampler" in card


def test_candidate_noise_scale_is_refused_for_a_base_without_noise(tiny_act):
    with pytest.raises(JitiSettingsError, match="set that instead"):
        make_policy(tiny_act, mode="full", num_candidates=3, critic_chunk_length=8, candidate_noise_scale=2.0)


def rows(batch: dict, start: int, stop: int) -> dict:
    return {k: v[start:stop] if isinstance(v, (torch.Tensor, list)) else v for k, v in batch.items()}


def _medoid_indices(candidates: torch.Tensor) -> list[int]:
    """(B, N, H, D) -> each row's medoid by a plain loop: the least summed distance to the row's other chunks."""
    candidates = candidates.double()
    count = candidates.shape[1]
    return [min(range(count), key=lambda i, row=row: sum(float((candidates[row, i] - candidates[row, j]).norm())
                                                          for j in range(count))) for row in range(len(candidates))]


def test_full_mode_executes_the_medoid_candidate(tiny_smolvla):
    """selection=medoid executes the chunk with the least summed distance to the others (computed here by a plain
    loop over the executed rows), whatever the critic says."""
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=6, selection="medoid")
    chunk = policy.predict_action_chunk(smolvla_batch(tiny_smolvla))
    medoids = _medoid_indices(policy.last_decision.candidates)  # (2, 6, 10, 7)
    assert [s["chosen_index"][0] for s in policy.episode_statistics] == medoids
    torch.testing.assert_close(chunk, policy.last_decision.candidates[torch.arange(2), torch.tensor(medoids)])


def test_the_medoid_keeps_the_bases_choice_on_medoid_discrete_dims(tiny_smolvla):
    """--policy.medoid_discrete_dims: the executed chunk is on candidate 0's side of 0 on every executed step of
    that dim, and it is the medoid (plain loop) of the candidates that are; a dim where the plain medoid leaves
    candidate 0's side is chosen, so the test tells the two rules apart."""
    batch = smolvla_batch(tiny_smolvla)
    plain = make_policy(tiny_smolvla, mode="full", num_candidates=8, selection="medoid")
    plain.predict_action_chunk(dict(batch))
    candidates = plain.last_decision.candidates  # (2, 8, 10, 7)
    sides = candidates > 0
    differs = [d for d in range(7) if not bool((sides[torch.arange(2), plain.last_decision.chosen_index, :, d]
                                                == sides[:, 0, :, d]).all())]
    assert differs, "no dim where the plain medoid leaves the base's side: the test would not discriminate"
    dim = differs[0]
    kept = make_policy(tiny_smolvla, mode="full", num_candidates=8, selection="medoid", medoid_discrete_dims=[dim])
    chunk = kept.predict_action_chunk(dict(batch))
    torch.testing.assert_close(kept.last_decision.candidates, candidates)  # the same noise, the same candidates
    for row in range(2):
        same = [i for i in range(8) if bool((sides[row, i, :, dim] == sides[row, 0, :, dim]).all())]
        expected = same[_medoid_indices(candidates[row:row + 1, same])[0]]
        assert kept.last_decision.chosen_index[row] == expected
        torch.testing.assert_close(chunk[row], candidates[row, expected])
    assert kept.last_decision.chosen_index.tolist() != plain.last_decision.chosen_index.tolist()


def test_the_split_trigger_lets_the_critic_choose_where_candidates_disagree(tiny_smolvla):
    """trigger_on_discrete_split with tau = 1e9: rows whose 8 candidates lie on both sides of 0 on the dim (here
    both rows: the tiny base's chunks are near 0 everywhere) intervene and execute the critic's best; without it
    none intervenes. Rows that do not split: tests/policies/test_decision.py."""
    from lerobot_jiti.intervention import discrete_split

    batch = smolvla_batch(tiny_smolvla)
    settings = dict(mode="jiti", num_candidates=8, threshold=1e9, default_chunk="medoid", medoid_discrete_dims=[6])
    triggered = make_policy(tiny_smolvla, trigger_on_discrete_split=True, **settings)
    triggered.predict_action_chunk(dict(batch))
    decision = triggered.last_decision
    assert discrete_split(decision.candidates, [6]).all() and decision.intervene.all()
    assert decision.chosen_index.tolist() == decision.scores.argmax(dim=1).tolist() != decision.default_index.tolist()
    plain = make_policy(tiny_smolvla, **settings)
    plain.critic.load_state_dict(triggered.critic.state_dict())
    plain.predict_action_chunk(dict(batch))
    assert not plain.last_decision.intervene.any()
    assert plain.last_decision.chosen_index.tolist() == decision.default_index.tolist()


def test_medoid_discrete_dims_outside_the_action_are_refused(tiny_smolvla):
    with pytest.raises(JitiSettingsError, match=r"must index this smolvla base's 7 action dimensions \(0 to 6"):
        make_policy(tiny_smolvla, mode="full", num_candidates=4, selection="medoid", medoid_discrete_dims=[7])


def test_jiti_with_the_medoid_as_default_chunk_watches_and_executes_it(tiny_smolvla):
    """default_chunk=medoid: every decision decodes and scores the N candidates; a row that does not intervene
    executes their medoid, and the trigger's q is the medoid's Q; one that does executes the best-scored."""
    batch = smolvla_batch(tiny_smolvla)
    never = make_policy(tiny_smolvla, mode="jiti", num_candidates=6, threshold=1e9, default_chunk="medoid")
    chunk = never.predict_action_chunk(dict(batch))
    decision = never.last_decision
    medoids = _medoid_indices(decision.candidates)
    assert decision.candidates.shape == (2, 6, 10, 7) and not decision.intervene.any()
    assert decision.chosen_index.tolist() == medoids == decision.default_index.tolist()
    torch.testing.assert_close(chunk, decision.candidates[torch.arange(2), torch.tensor(medoids)])
    torch.testing.assert_close(decision.q_default, decision.scores[torch.arange(2), torch.tensor(medoids)])
    assert [s["q"][0] for s in never.episode_statistics] == pytest.approx(decision.q_default.tolist())
    assert medoids != [0, 0]  # here the medoid is not the base's own chunk, so the test tells them apart

    always = make_policy(tiny_smolvla, mode="jiti", num_candidates=6, threshold=0.0, default_chunk="medoid")
    always.critic.load_state_dict(never.critic.state_dict())
    run_decisions(always, batch, 11)  # the second decision has a history: dq > 0 intervenes
    decision = always.last_decision
    assert decision.intervene.all()
    assert decision.chosen_index.tolist() == decision.scores.argmax(dim=1).tolist()


def test_a_saved_medoid_default_leaves_mode_off_the_base_alone(tiny_smolvla):
    """A checkpoint saved with default_chunk=medoid and run with mode off executes the base's own chunk."""
    batch = smolvla_batch(tiny_smolvla)
    off = make_policy(tiny_smolvla, mode="off", num_candidates=1, default_chunk="medoid")
    reference = make_policy(tiny_smolvla, mode="off", num_candidates=1)
    torch.testing.assert_close(off.predict_action_chunk(dict(batch)), reference.predict_action_chunk(dict(batch)))
    assert off.last_decision.candidates.shape[1] == 1


@pytest.mark.parametrize(("temperature", "expected"), [(1e-9, "argmax of Q"), (1e9, "argmax of the uniforms")])
def test_softmax_selection_draws_from_each_episodes_candidate_stream(tiny_smolvla, temperature, expected):
    """selection=softmax turns the candidate stream's uniforms, drawn after the candidates' noise, into a draw
    from softmax(Q / beta): a tiny beta takes the best-scored candidate, a huge one the largest uniform."""
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=5, selection="softmax",
                         selection_temperature=temperature)
    batch = smolvla_batch(tiny_smolvla)
    policy.predict_action_chunk(dict(batch))
    streams = EpisodeNoiseStreams(0, policy.sampler.noise_shape)
    streams.start_episodes(batch["task"])
    streams.default_noise(torch.device("cpu")), streams.candidate_noise(4, torch.device("cpu"))
    uniforms = streams.selection_uniforms(5, torch.device("cpu"))
    reference = policy.last_decision.scores if expected == "argmax of Q" else uniforms
    assert policy.last_decision.chosen_index.tolist() == reference.argmax(dim=1).tolist()


@pytest.mark.parametrize("selection", ["best", "random", "softmax", "medoid"])
def test_an_episode_decides_alike_in_any_batch(tiny_smolvla, selection):
    """The second episode of a task gets the same chunks whether it runs as row 1 of a batch of two or alone
    after the first: lerobot-eval runs with other batch sizes or episode counts stay paired."""
    batch = smolvla_batch(tiny_smolvla)
    together = make_policy(tiny_smolvla, mode="full", num_candidates=4, selection=selection)
    both = run_decisions(together, batch, 25)
    alone = make_policy(tiny_smolvla, mode="full", num_candidates=4, selection=selection)
    alone.critic.load_state_dict(together.critic.state_dict())  # one critic (both are randomly initialised)
    first, second = run_decisions(alone, rows(batch, 0, 1), 25), run_decisions(alone, rows(batch, 1, 2), 25)
    torch.testing.assert_close(torch.cat([first, second], dim=1), both)
    assert [s["chosen_index"] for s in alone.episode_statistics] == [s["chosen_index"] for s in together.episode_statistics]


def test_the_critic_reads_the_steps_since_reset_with_a_time_scale(tiny_smolvla, monkeypatch):
    """With critic_time_scale the critic's input is the observation's features with t / scale appended, t the
    steps executed since reset() at each decision (0, 10, 20 for a base executing 10 rows); a reset restarts it."""
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=3, critic_time_scale=40.0)
    assert policy.critic.feature_dim == policy.features.dim + 1
    seen = []
    score = policy.critic.score
    monkeypatch.setattr(policy.critic, "score", lambda features, candidates: seen.append(features) or score(
        features, candidates))
    batch = smolvla_batch(tiny_smolvla)
    run_decisions(policy, batch, 25)
    run_decisions(policy, batch, 1)
    assert [f[:, -1].tolist() for f in seen] == [[0.0, 0.0], [0.25, 0.25], [0.5, 0.5], [0.0, 0.0]]
    features = policy.features.of_encoding(policy.sampler.encode(policy.sampler.observe(dict(batch))), batch)
    torch.testing.assert_close(seen[-1][:, :-1], features)  # the observation's features themselves, unchanged


def test_a_recorded_branch_state_gets_the_elapsed_time_a_time_reading_critic_expects(tiny_smolvla):
    """`lerobot-jiti-report branch --rescore` with a critic that reads the elapsed time, over features recorded by a
    checkpoint without it: the branch step is appended as t / scale; a critic without it reads them unchanged."""
    from lerobot_jiti.critic.branching import recorded_critic_input

    timed, plain = make_policy(tiny_smolvla, critic_time_scale=40.0), make_policy(tiny_smolvla)
    recorded = torch.randn(1, plain.features.dim)
    torch.testing.assert_close(recorded_critic_input(timed, recorded, 20), torch.cat([recorded, torch.tensor([[0.5]])], 1))
    assert recorded_critic_input(plain, recorded, 20) is recorded
    assert timed.critic.score(recorded_critic_input(timed, recorded, 20), torch.zeros(1, 2, 10, 7)).shape == (1, 2)


def test_without_a_time_scale_the_critic_reads_the_features_alone(tiny_smolvla):
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=3)
    assert policy.critic.feature_dim == policy.features.dim


def test_predict_action_chunk_is_refused_for_a_critic_reading_elapsed_time(tiny_smolvla):
    """The async server's entry point executes an unknown number of a chunk's rows, so the step count the
    critic reads would drift silently: refused, naming what works."""
    policy = make_policy(tiny_smolvla, critic_time_scale=40.0)
    with pytest.raises(ValueError, match="predict_action_chunk cannot know.*select_action"):
        policy.predict_action_chunk(smolvla_batch(tiny_smolvla))
    assert make_policy(tiny_smolvla).predict_action_chunk(smolvla_batch(tiny_smolvla)).shape[1] == 10


def test_off_mode_equals_the_base_policy(tiny_smolvla):
    policy = make_policy(tiny_smolvla, mode="off", num_candidates=1)
    batch = smolvla_batch(tiny_smolvla)
    chunk = policy.predict_action_chunk(dict(batch))
    streams = EpisodeNoiseStreams(0, policy.sampler.noise_shape)  # seed 0, the first two episodes of the task
    streams.start_episodes(batch["task"])
    policy.base.reset()
    own = policy.base.predict_action_chunk(dict(batch), noise=streams.default_noise(torch.device("cpu")))
    torch.testing.assert_close(chunk, own, atol=1e-5, rtol=1e-4)
    assert all(s["interventions"] == 0 for s in policy.episode_statistics)


def test_jiti_mode_intervenes_only_on_fluctuation(tiny_smolvla):
    batch = smolvla_batch(tiny_smolvla)
    never = make_policy(tiny_smolvla, mode="jiti", threshold=1e9)
    run_decisions(never, batch, 40)
    assert all(s["interventions"] == 0 and s["decisions"] == 4 for s in never.episode_statistics)
    assert all(s["chosen_index"] == [0, 0, 0, 0] for s in never.episode_statistics)
    always = make_policy(tiny_smolvla, mode="jiti", threshold=0.0)
    run_decisions(always, batch, 40)
    for s in always.episode_statistics:
        # The first decision has no history (dq = 0); later ones intervene whenever dq > 0.
        assert s["intervened"] == [dq > 0.0 for dq in s["dq"]]
        assert s["intervened"][0] is False and s["interventions"] >= 1


def test_an_untrained_critic_is_warned_about_once_when_it_chooses_and_a_loaded_one_never(tiny_smolvla, tmp_path,
                                                                                          caplog):
    from lerobot.configs import PreTrainedConfig

    untrained = "the Elegance Critic is randomly initialised"
    batch = smolvla_batch(tiny_smolvla)
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=2)
    with caplog.at_level("WARNING"):
        run_decisions(policy, batch, 25)  # three decisions: warned once
    assert caplog.text.count(untrained) == 1
    caplog.clear()
    policy.save_pretrained(tmp_path / "ckpt")
    for reloaded in (JitiPolicy.from_pretrained(tmp_path / "ckpt"),  # its own config
                     JitiPolicy.from_pretrained(tmp_path / "ckpt", config=PreTrainedConfig.from_pretrained(
                         tmp_path / "ckpt")),  # a config given (pretrained_path unset): the weights still load
                     make_policy(tiny_smolvla, mode="off", num_candidates=1),  # the base alone: no choice
                     make_policy(tiny_smolvla, mode="full", num_candidates=2, selection="random"),  # Q unused
                     make_policy(tiny_smolvla, mode="full", num_candidates=2, selection="medoid")):
        with caplog.at_level("WARNING"):
            run_decisions(reloaded, batch, 11)
    assert untrained not in caplog.text
    for chooses_without_q in ("random", "medoid"):  # JITI's trigger still reads the untrained critic's values
        caplog.clear()
        with caplog.at_level("WARNING"):
            run_decisions(make_policy(tiny_smolvla, mode="jiti", selection=chooses_without_q), batch, 11)
        assert caplog.text.count(untrained) == 1


def test_nan_critic_falls_back_to_the_base_chunk(tiny_smolvla, caplog):
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=4)
    with torch.no_grad():
        for param in policy.critic.parameters():
            param.fill_(float("nan"))
    batch = smolvla_batch(tiny_smolvla)
    with caplog.at_level("WARNING"):
        chunk = policy.predict_action_chunk(dict(batch))
    reference = make_policy(tiny_smolvla, mode="off", num_candidates=1).predict_action_chunk(dict(batch))
    torch.testing.assert_close(chunk, reference, atol=1e-5, rtol=1e-4)
    assert "non-finite" in caplog.text
    assert all(s["chosen_index"] == [0] for s in policy.episode_statistics)


def test_critic_exception_falls_back_and_logs_once(tiny_smolvla, caplog, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    policy = make_policy(tiny_smolvla, mode="jiti", threshold=0.0, critic_errors="fall_back")  # the default
    monkeypatch.setattr(policy.critic, "score", broken)
    batch = smolvla_batch(tiny_smolvla)
    with caplog.at_level("WARNING"):
        run_decisions(policy, batch, 30)
    assert caplog.text.count("critic failed") == 1
    assert all(s["interventions"] == 0 and s["critic_failures"] == 3 for s in policy.episode_statistics)
    strict = make_policy(tiny_smolvla, mode="jiti", threshold=0.0, critic_errors="raise")
    monkeypatch.setattr(strict.critic, "score", broken)
    with pytest.raises(RuntimeError, match="boom"):
        run_decisions(strict, batch, 1)
    with pytest.raises(JitiSettingsError, match="critic_errors"):
        JitiConfig(base_policy_path="x", device="cpu", critic_errors="ignore")


def test_train_mode_keeps_the_base_frozen(tiny_smolvla):
    policy = make_policy(tiny_smolvla)
    policy.train()
    assert policy.critic.training and not policy.base.training
    assert all(not p.requires_grad for p in policy.base.parameters())
    # the state dict holds the critic and its Cal-QL training state (target critic, actor), never the base
    assert all(key.split(".")[0] in ("critic", "calql") for key in policy.state_dict())
    trainable = sum(p.numel() for group in policy.get_optim_params() for p in group["params"])
    actor = sum(p.numel() for p in policy.calql.actor.parameters())
    assert trainable == sum(p.numel() for p in policy.critic.parameters()) + actor


def test_save_and_reload_gives_identical_actions(tiny_smolvla, tmp_path):
    policy = make_policy(tiny_smolvla, mode="full", num_candidates=4, seed=3)
    batch = smolvla_batch(tiny_smolvla)
    before = run_decisions(policy, batch, 12)
    policy.save_pretrained(tmp_path / "ckpt")
    assert (tmp_path / "ckpt" / "policy_preprocessor.json").is_file()
    reloaded = JitiPolicy.from_pretrained(tmp_path / "ckpt")
    after = run_decisions(reloaded, batch, 12)
    torch.testing.assert_close(before, after)
    assert reloaded.episode_statistics[-1]["chosen_index"] == policy.episode_statistics[-1]["chosen_index"]


def test_embedded_base_makes_the_checkpoint_portable(tiny_smolvla, tmp_path):
    base_copy = shutil.copytree(tiny_smolvla, tmp_path / "base")
    base_config = json.loads((base_copy / "config.json").read_text())
    base_config["pretrained_path"] = str(tmp_path / "run" / "checkpoints" / "last")  # as a resumed lerobot-train writes
    (base_copy / "config.json").write_text(json.dumps(base_config))
    policy = make_policy(base_copy, embed_base_policy=True, mode="full", num_candidates=2)
    policy.save_pretrained(tmp_path / "ckpt")
    saved = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    assert saved["base_policy_path"] == "base_policy" and saved["base_policy_revision"] is None  # not this machine's
    embedded = json.loads((tmp_path / "ckpt" / "base_policy" / "config.json").read_text())
    assert embedded["pretrained_path"] is None and {k: v for k, v in embedded.items() if k != "pretrained_path"} == {
        k: v for k, v in base_config.items() if k != "pretrained_path"}
    assert json.loads((base_copy / "config.json").read_text()) == base_config  # the source is untouched
    shutil.rmtree(base_copy)  # the original base is gone: only the embedded copy remains
    reloaded = JitiPolicy.from_pretrained(tmp_path / "ckpt")
    assert reloaded.config.base_policy_path == str(tmp_path / "ckpt" / "base_policy")
    assert reloaded.predict_action_chunk(smolvla_batch(tiny_smolvla)).shape == (2, 10, 7)


def test_critic_path_loads_weights_and_checks_the_base(tiny_smolvla, tiny_smolvla_6d, tmp_path):
    trained = make_policy(tiny_smolvla, mode="full", num_candidates=2)
    with torch.no_grad():
        for param in trained.critic.parameters():
            param.add_(0.5)
        for param in trained.calql.parameters():  # the training state: target critic, actor, multiplier
            param.add_(0.25)
    trained.save_pretrained(tmp_path / "critic")
    loaded = make_policy(tiny_smolvla, critic_path=str(tmp_path / "critic"), mode="full", num_candidates=2)
    for a, b in zip(trained.critic.state_dict().values(), loaded.critic.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    # the checkpoint's Cal-QL state comes along (training continues from it), not a fresh one
    for a, b in zip(trained.calql.state_dict().values(), loaded.calql.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(JitiSettingsError, match="critic_action_dim: critic 7 vs this policy 6"):
        make_policy(tiny_smolvla_6d, critic_path=str(tmp_path / "critic"), mode="full", num_candidates=2)
    for setting, message in ((dict(critic_chunk_length=5), "critic_chunk_length: critic 10 vs this policy 5"),
                             (dict(critic_time_scale=400.0), "critic_time_scale: critic None vs this policy 400.0"),
                             (dict(critic_hidden_dims=(64, 64)), r"critic_hidden_dims: critic \[256, 256\] vs this"),
                             (dict(critic_ensemble_size=3), "critic_ensemble_size: critic 2 vs this policy 3"),
                             (dict(critic_feature_source="observation"), "critic_feature_dim: critic 64 vs this policy 104")):
        with pytest.raises(JitiSettingsError, match=message):
            make_policy(tiny_smolvla, critic_path=str(tmp_path / "critic"), mode="full", num_candidates=2, **setting)


def test_a_checkpoint_loads_its_own_critic_after_the_one_its_training_started_from_is_gone(tiny_smolvla, tmp_path):
    """A critic trained on from --policy.critic_path saves that path as a record; loading the checkpoint reads its
    own weights, not the path's (which may name a folder of another machine), and a --policy.critic_path given
    with --policy.path, which those weights would replace, is refused."""
    make_policy(tiny_smolvla, mode="full", num_candidates=2).save_pretrained(tmp_path / "start")
    trained = make_policy(tiny_smolvla, critic_path=str(tmp_path / "start"), mode="full", num_candidates=2)
    with torch.no_grad():
        for param in trained.critic.parameters():
            param.add_(0.5)
    trained.save_pretrained(tmp_path / "trained")
    shutil.rmtree(tmp_path / "start")
    loaded = JitiPolicy.from_pretrained(tmp_path / "trained")
    for a, b in zip(trained.critic.state_dict().values(), loaded.critic.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    assert loaded.config.critic_path == str(tmp_path / "start")  # kept as the record of where training started
    config = JitiConfig.from_pretrained(tmp_path / "trained")
    config.critic_path = str(tmp_path / "trained")
    with pytest.raises(JitiSettingsError, match="--policy.critic_path=.* would be silently ignored"):
        JitiPolicy.from_pretrained(tmp_path / "trained", config=config)


def test_a_checkpoint_is_read_with_the_time_input_it_was_trained_with(tiny_smolvla, tmp_path):
    """An override of critic_time_scale on a saved critic (lerobot-eval --policy.path=... --policy.critic_time_scale=)
    is refused: without the input the weights would not fit, on another scale they would fit and misread time."""
    make_policy(tiny_smolvla, critic_time_scale=520.0).save_pretrained(tmp_path / "timed")
    make_policy(tiny_smolvla).save_pretrained(tmp_path / "plain")
    for folder, override in (("timed", 400.0), ("timed", None), ("plain", 520.0)):
        config = JitiConfig.from_pretrained(tmp_path / folder)
        trained = config.critic_time_scale
        config.critic_time_scale = override
        with pytest.raises(JitiSettingsError, match=(
                rf"trained with other settings than this command gives \(critic_time_scale: critic {trained} vs "
                rf"this policy {override}\): remove --policy.critic_time_scale \(the checkpoint's own values apply\)")):
            JitiPolicy.from_pretrained(tmp_path / folder, config=config)
    config = JitiConfig.from_pretrained(tmp_path / "timed")
    assert JitiPolicy.from_pretrained(tmp_path / "timed", config=config).config.critic_time_scale == 520.0


@pytest.mark.parametrize(
    ("override", "refused"),
    [
        (dict(critic_chunk_length=5), ["critic_chunk_length: critic 10 vs this policy 5"]),
        (dict(critic_hidden_dims=[64, 64]), ["critic_hidden_dims: critic [256, 256] vs this policy [64, 64]"]),
        (dict(critic_ensemble_size=3, critic_layer_norm=False),
         ["critic_ensemble_size: critic 2 vs this policy 3", "critic_layer_norm: critic True vs this policy False"]),
        (dict(critic_feature_source="observation"),
         ["critic_feature_source: critic base vs this policy observation"]),
        (dict(critic_state_embedding_dim=128), ["critic_state_embedding_dim: critic 256 vs this policy 128"]),
    ],
    ids=["chunk-length", "hidden-dims", "heads-and-layer-norm", "feature-source", "state-embedding"],
)
def test_an_override_of_what_defines_the_saved_critic_is_refused_by_name(tiny_smolvla, tmp_path, override, refused):
    """`--policy.path=<checkpoint> --policy.<field>=...` for a field of CRITIC_DEFINITION_FIELDS: one error that
    names each flag, instead of a weight-size error from torch or (feature source, time scale) weights that load
    and misread every input. Settings of the decision (mode, threshold, N) stay free to change."""
    make_policy(tiny_smolvla, critic_feature_source="base").save_pretrained(tmp_path / "ckpt")
    config = JitiConfig.from_pretrained(tmp_path / "ckpt")
    for field, value in override.items():
        setattr(config, field, value)
    with pytest.raises(JitiSettingsError) as refusal:
        JitiPolicy.from_pretrained(tmp_path / "ckpt", config=config)
    message = str(refusal.value)
    assert f"({'; '.join(refused)})" in message
    assert f"remove {', '.join(f'--policy.{field}' for field in override)} (the checkpoint's own values apply)" in message
    config = JitiConfig.from_pretrained(tmp_path / "ckpt")
    config.mode, config.threshold, config.num_candidates = "full", 0.5, 3
    config.critic_hidden_dims = (256, 256)  # a tuple where the saved config holds a list: the same network
    config.critic_feature_source = "auto"  # resolves to the base's features, as the checkpoint's "base"
    policy = JitiPolicy.from_pretrained(tmp_path / "ckpt", config=config)
    assert policy.config.num_candidates == 3 and policy.predict_action_chunk(smolvla_batch(tiny_smolvla)).shape[1] == 10


# --- bad inputs ------------------------------------------------------------------------------------------


def test_missing_base_path_is_refused():
    with pytest.raises(ValueError, match="base_policy_path is required"):
        JitiPolicy(JitiConfig(device="cpu", push_to_hub=False))


def test_nonexistent_base_path_is_explained(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a local folder and could not be fetched"):
        make_policy(tmp_path / "does_not_exist")


def test_base_folder_without_config(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="has no config.json"):
        make_policy(tmp_path / "empty")


def test_k_longer_than_executed_rows_is_refused(tiny_smolvla):
    with pytest.raises(ValueError, match="exceeds the base policy's n_action_steps"):
        make_policy(tiny_smolvla, critic_chunk_length=11)


def test_deterministic_base_without_fallback(tiny_act):
    with pytest.raises(ValueError, match="has no candidate sampler"):
        make_policy(tiny_act, allow_fallback_sampler=False)


def test_act_base_runs_with_the_fallback(tiny_act):
    policy = make_policy(tiny_act, mode="full", num_candidates=3, critic_chunk_length=8)
    batch = {"observation.state": torch.randn(1, 8), "observation.environment_state": torch.randn(1, 6)}
    assert policy.predict_action_chunk(batch).shape == (1, 8, 7)


def test_observation_of_another_layout_is_refused_before_the_base_runs(tiny_act):
    """An env whose state layout changed since the checkpoint (e.g. 45 -> 51 values) gets a clear error."""
    policy = make_policy(tiny_act, mode="full", num_candidates=3, critic_chunk_length=8)
    batch = {"observation.state": torch.randn(1, 8), "observation.environment_state": torch.randn(1, 9)}
    for decide in (policy.predict_action_chunk, policy.select_action):
        with pytest.raises(ValueError, match="observation.environment_state has 9 values per step but the base "
                                             "policy of this checkpoint was trained on 6"):
            decide(dict(batch))


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (dict(mode="full", num_candidates=1), "needs --policy.num_candidates >= 2"),
        (dict(mode="sometimes"), "is not one of"),
        (dict(selection="best_of_luck"), "is not one of"),
        (dict(critic_refinement="vlm"), "needs --policy.critic_refinement_model"),
        (dict(critic_refinement_model="x"), "only used with --policy.critic_refinement=vlm"),
        (dict(threshold=-0.1), "threshold"),
        (dict(sampler="perturbation", allow_fallback_sampler=False), "contradicts"),
        (dict(branch_ranking_temperature=0.0), "must be > 0"),
        (dict(branch_ranking_batch_size=0), "branch_ranking_batch_size >= 1"),
        (dict(candidate_noise_scale=0.0), "candidate_noise_scale must be a positive, finite"),
        (dict(candidate_noise_scale=float("nan")), "candidate_noise_scale must be a positive, finite"),
        (dict(default_chunk="mean"), "default_chunk='mean' is not one of"),
        (dict(selection="softmax", selection_temperature=0.0), "selection_temperature must be a finite number > 0"),
        (dict(selection="softmax", selection_temperature=float("inf")), "selection_temperature must be a finite"),
        (dict(selection="medoid", mode="full", medoid_discrete_dims=[6, 6]), "must be distinct action indices"),
        (dict(trigger_on_discrete_split=True, medoid_discrete_dims=[6]),
         "trigger_on_discrete_split needs --policy.default_chunk=medoid"),
        (dict(trigger_on_discrete_split=True, default_chunk="medoid"), "and --policy.medoid_discrete_dims naming"),
    ],
)
def test_contradictory_settings_are_refused_when_the_config_is_built(settings, message):
    with pytest.raises(JitiSettingsError, match=message):
        JitiConfig(base_policy_path="x", device="cpu", **settings)


@pytest.mark.parametrize(
    ("settings", "typed", "message"),
    [
        (dict(mode="off", num_candidates=8), {"mode", "num_candidates"}, "num_candidates=8 would be silently ignored"),
        (dict(mode="off", selection="worst"), {"mode", "selection"}, "has no effect with --policy.mode=off"),
        (dict(mode="off", candidate_noise_scale=1.5), {"mode", "candidate_noise_scale"},
         "candidate_noise_scale=1.5 would be silently ignored"),
        (dict(base_policy_path="no/such/folder/here"), {"base_policy_path"}, "no such folder"),
        (dict(critic_path="owner/critic"), {"critic_path"}, "the Hugging Face Hub is offline"),
        (dict(push_to_hub=True, repo_id="me/critic"), {"repo_id"}, "needs the Hugging Face Hub, but HF_HUB_OFFLINE=1"),
        (dict(branch_ranking_weight=3.0), {"branch_ranking_weight"},
         "only shapes the ranking loss on --policy.branch_data, which is not set"),
        (dict(mode="full", default_chunk="medoid"), {"mode", "default_chunk"},
         "never happens with --policy.mode=full, so it would be silently ignored"),
        (dict(selection="medoid", selection_temperature=0.05), {"selection", "selection_temperature"},
         "only shapes --policy.selection=softmax, not medoid, so it would be silently ignored"),
        (dict(mode="jiti", medoid_discrete_dims=[6]), {"medoid_discrete_dims"},
         r"only shapes the medoid, which this run never takes \(--policy.mode=jiti, --policy.selection=best, "
         r"--policy.default_chunk=base\), so it would be silently ignored"),
        (dict(mode="off", selection="medoid", medoid_discrete_dims=[6]), {"medoid_discrete_dims"},
         "only shapes the medoid, which this run never takes"),
        (dict(mode="full", selection="medoid", medoid_discrete_dims=[6], trigger_on_discrete_split=True),
         {"mode", "trigger_on_discrete_split"}, "adds to JITI's trigger, which --policy.mode=full does not use"),
    ],
)
def test_what_the_user_typed_and_the_run_cannot_use_is_refused(settings, typed, message, monkeypatch):
    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_OFFLINE", True)
    config = JitiConfig(**{"base_policy_path": "x", "device": "cpu", "push_to_hub": False, **settings})
    config.check_typed_settings(set())  # from defaults or a saved checkpoint: never refused for being unused
    with pytest.raises(JitiSettingsError, match=message):
        config.check_typed_settings(typed)


def test_unreadable_checkpoint(tiny_smolvla, tmp_path):
    make_policy(tiny_smolvla, mode="full", num_candidates=2).save_pretrained(tmp_path / "ckpt")
    (tmp_path / "ckpt" / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="corrupt or truncated"):
        JitiPolicy.from_pretrained(tmp_path / "ckpt")
    (tmp_path / "ckpt" / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="has no weights file"):
        JitiPolicy.from_pretrained(tmp_path / "ckpt")


def test_feature_source_base_needs_exposed_features(tiny_act):
    with pytest.raises(ValueError, match="exposes no features"):
        make_policy(tiny_act, critic_feature_source="base", critic_chunk_length=8)


def test_noise_and_rtc_kwargs_are_refused(tiny_smolvla):
    policy = make_policy(tiny_smolvla)
    batch = smolvla_batch(tiny_smolvla)
    with pytest.raises(ValueError, match="draws its own candidate noise"):
        policy.predict_action_chunk(dict(batch), noise=torch.zeros(1))
    with pytest.raises(ValueError, match="real-time chunking"):
        policy.predict_action_chunk(dict(batch), inference_delay=2)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["lerobot-eval", "--policy.path=p", "--output_dir=out/a"], "out/a"),
        (["lerobot-eval", "--output_dir", "out/b", "--seed=1"], "out/b"),
        (["lerobot-eval", "--policy.path=p"], None),
    ],
)
def test_the_episode_log_finds_lerobot_evals_output_folder(argv, expected):
    """Without --policy.stats_dir, lerobot-eval's episodes go beside its eval_info.json: the folder is read from its
    command line (both flag forms) the way LeRobot's parser reads a plain option."""
    from pathlib import Path

    from lerobot_jiti.policies.jiti.episode_log import lerobot_eval_output_dir, running_lerobot_eval

    assert running_lerobot_eval(argv)
    assert lerobot_eval_output_dir(argv) == (Path(expected) if expected else None)


def test_a_saved_config_read_under_a_command_line_is_not_held_to_its_typed_settings(monkeypatch):
    """`--policy.critic_path` is read while lerobot-train's command line holds the new run's settings (here the
    ranking loss's weight, with its branch data): the saved critic's config, which has no branch data, is not
    refused for them; the config the command line builds still is."""
    from lerobot_jiti.policies.jiti.checkpoint_io import read_jiti_config

    monkeypatch.setattr("sys.argv", ["lerobot-train", "--policy.branch_data=train.json",
                                     "--policy.branch_ranking_weight=3"])
    shipped = Path(__file__).resolve().parents[2] / "examples" / "checkpoints" / "jiti_libero_elegant"
    assert read_jiti_config(shipped).branch_data is None
    with pytest.raises(JitiSettingsError, match="only shapes the ranking loss"):
        JitiConfig(base_policy_path="x", device="cpu")
