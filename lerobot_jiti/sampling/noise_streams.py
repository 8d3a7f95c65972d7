"""Per-episode noise streams: what makes JITI's sampling reproducible and its evaluations paired.

Every episode (one batch row between two `reset()`s) gets two private generators, both seeded from
(seed, e), e the how-many-th episode of its task this policy has started (each task counts its own):

- the *default* stream gives the base policy's own chunk at every decision, so that chunk is the same
  whatever the mode, N, or the interventions so far;
- the *candidate* stream gives the other N-1 candidates and the random rules' draws (the random-choice index,
  the softmax rule's uniforms). It is drawn at every decision, whether or not that row intervenes, so a row's
  candidates never depend on what the other rows of the batch did.

An episode's noise therefore depends neither on the batch size nor on how many episodes of other tasks ran
before it: `lerobot-eval` runs that differ in `--eval.batch_size` or `--eval.n_episodes` still give the same
noise to the episodes they share (episode e of a task = LIBERO init state e), which is what makes the McNemar
tests between variants paired in the noise as well as in the initial state.

The task chooses the counter, not the seed: episode e of every task draws the same noise, as it starts from
init state e of its own task (common random numbers; the tasks' observations differ from the first step, so
their chunks do too). That is also what every evaluation recorded so far drew, one task per process, when a
diffusion base's observation history dropped the task and every episode counted under "": the empty middle
field of the seed string keeps those episodes reproducible.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from collections.abc import Sequence

import torch
from torch import Tensor


class EpisodeNoiseStreams:
    """Default-chunk and candidate noise for a batch of episodes; see the module docstring."""

    def __init__(self, seed: int, noise_shape: tuple[int, int]):
        self.seed = seed
        self.noise_shape = noise_shape
        self._episodes_started: Counter[str] = Counter()
        self._default: list[torch.Generator] = []
        self._candidates: list[torch.Generator] = []

    @property
    def batch_size(self) -> int:
        """Rows of the current batch of episodes; 0 before `start_episodes` and after `end_episodes`."""
        return len(self._default)

    def start_episodes(self, tasks: Sequence[str]) -> None:
        """Seed one pair of streams per batch row; `tasks[row]` is that episode's task ("" if unknown)."""
        self._default, self._candidates = [], []
        for task in tasks:
            ordinal = self._episodes_started[task]
            self._episodes_started[task] += 1
            digest = hashlib.sha256(f"{self.seed}||{ordinal}".encode()).digest()
            self._default.append(torch.Generator().manual_seed(int.from_bytes(digest[:8], "little") >> 1))
            self._candidates.append(torch.Generator().manual_seed(int.from_bytes(digest[8:16], "little") >> 1))

    def end_episodes(self) -> None:
        """Forget the streams: the next decision starts new episodes."""
        self._default, self._candidates = [], []

    def default_noise(self, device: torch.device) -> Tensor:
        """(B, H_model, D_model) noise of the base policy's own chunk."""
        return self._draw(self._default, 1, device)[:, 0]

    def candidate_noise(self, num_candidates: int, device: torch.device) -> Tensor:
        """(B, M, H_model, D_model) noise of the other M candidates (M may be 0)."""
        return self._draw(self._candidates, num_candidates, device)

    def random_indices(self, num_candidates: int, device: torch.device) -> Tensor:
        """(B,) uniform candidate indices in [0, N), for the random-choice baseline."""
        drawn = [torch.randint(num_candidates, (1,), generator=g) for g in self._require(self._candidates)]
        return torch.cat(drawn).to(device)

    def selection_uniforms(self, num_candidates: int, device: torch.device) -> Tensor:
        """(B, N) draws in [0, 1), one per candidate, for the softmax rule's Gumbel noise."""
        drawn = [torch.rand((1, num_candidates), generator=g) for g in self._require(self._candidates)]
        return torch.cat(drawn).to(device)

    def _draw(self, generators: list[torch.Generator], count: int, device: torch.device) -> Tensor:
        rows = [torch.randn((1, count, *self.noise_shape), generator=g) for g in self._require(generators)]
        return torch.cat(rows).to(device)

    def _require(self, generators: list[torch.Generator]) -> list[torch.Generator]:
        if not generators:
            raise RuntimeError("start_episodes() must be called before drawing noise for a new batch of episodes")
        return generators
