"""Per-episode noise streams: an episode's noise depends on (seed, its number within its task), nothing else."""

from __future__ import annotations

import pytest
import torch

from lerobot_jiti.sampling.noise_streams import EpisodeNoiseStreams

SHAPE = (4, 3)
CPU = torch.device("cpu")


def draws(streams: EpisodeNoiseStreams, decisions: int) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    return [(streams.default_noise(CPU), streams.candidate_noise(5, CPU), streams.random_indices(6, CPU),
             streams.selection_uniforms(6, CPU)) for _ in range(decisions)]


def test_an_episodes_noise_does_not_depend_on_the_batch_size():
    one_batch = EpisodeNoiseStreams(7, SHAPE)
    one_batch.start_episodes(["pick"] * 4)
    together = draws(one_batch, 3)
    two_batches = EpisodeNoiseStreams(7, SHAPE)
    halves = []
    for _ in range(2):
        two_batches.start_episodes(["pick"] * 2)
        halves.append(draws(two_batches, 3))
    for decision in range(3):
        for part in range(4):
            joined = torch.cat([halves[0][decision][part], halves[1][decision][part]])
            torch.testing.assert_close(together[decision][part], joined, rtol=0, atol=0)
    assert together[0][0].shape == (4, *SHAPE) and together[0][1].shape == (4, 5, *SHAPE)


def test_episodes_are_counted_per_task_and_streams_differ():
    streams = EpisodeNoiseStreams(7, SHAPE)
    streams.start_episodes(["pick", "pick"])
    first = streams.default_noise(CPU)
    streams.start_episodes(["place"])
    place = streams.default_noise(CPU)
    fresh = EpisodeNoiseStreams(7, SHAPE)
    fresh.start_episodes(["place"])
    torch.testing.assert_close(place, fresh.default_noise(CPU), rtol=0, atol=0)  # other tasks ran first: no effect
    assert not torch.equal(first[0], first[1])  # two episodes of one task get different noise
    torch.testing.assert_close(place, first[:1], rtol=0, atol=0)  # episode 0 of every task: common noise
    other_seed = EpisodeNoiseStreams(8, SHAPE)
    other_seed.start_episodes(["pick"])
    assert not torch.equal(other_seed.default_noise(CPU), first[:1])


def test_the_recorded_evaluations_noise_is_kept():
    """Every evaluation recorded under examples/reproduce drew these values (seed 0, episodes 0-2 of a task, then
    counted under "" because a diffusion base's observation history dropped the task): a change of the seed
    string would leave those episodes irreproducible, so it must fail here first."""
    streams = EpisodeNoiseStreams(0, SHAPE)
    streams.start_episodes(["pick up the ketchup and place it in the basket"] * 3)
    expected = torch.tensor([[-0.541759729385376, 0.6635249853134155], [0.3751237392425537, -0.0909690111875534],
                             [-1.4540984630584717, 0.9078488945960999]])
    torch.testing.assert_close(streams.default_noise(CPU)[:, 0, :2], expected, rtol=0, atol=1e-7)


def test_random_indices_are_uniform():
    streams = EpisodeNoiseStreams(0, SHAPE)
    streams.start_episodes([""] * 4000)
    counts = torch.bincount(streams.random_indices(4, CPU), minlength=4).float() / 4000
    assert torch.all((counts - 0.25).abs() < 0.03)


def test_drawing_before_episodes_start_is_refused():
    streams = EpisodeNoiseStreams(0, SHAPE)
    streams.start_episodes(["pick"])
    streams.end_episodes()
    assert streams.batch_size == 0
    with pytest.raises(RuntimeError, match="start_episodes"):
        streams.default_noise(CPU)


def test_selection_uniforms_lie_in_the_unit_interval_one_per_candidate():
    streams = EpisodeNoiseStreams(0, SHAPE)
    streams.start_episodes([""] * 500)
    uniforms = streams.selection_uniforms(8, CPU)
    assert uniforms.shape == (500, 8) and float(uniforms.min()) >= 0.0 and float(uniforms.max()) < 1.0
    assert abs(float(uniforms.mean()) - 0.5) < 0.02
