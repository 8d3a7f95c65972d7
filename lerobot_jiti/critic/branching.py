"""Does the critic choose well among the N candidates of ONE state? A counterfactual check by branching.

`lerobot-jiti-report rank` (`critic/ranking.py`) compares recorded chunks of *different* episodes; a critic that
only reads how promising a state is passes it. JITI asks more: at one state, among the N chunks the base proposes,
Q must be highest for the chunk that ends better. Simulation can answer that directly:

- the trunk: on a LIBERO-Elegant init state, the base runs alone (`mode=off`, exactly the base) up to a branch
  step t (a decision step). A second copy of the checkpoint in `mode=full`, fed the same observations, proposes
  its N candidates at t with their critic values (its own choice is not executed);
- the branches: N copies of the simulation replay the trunk's actions up to t (MuJoCo is deterministic: every
  copy's observation at t must equal the trunk's, or the check stops), copy i executes candidate i, and the base
  continues every copy to the episode's end; the env's verdicts say which candidates ended elegant / successful.
  With `repeats=R` every candidate is continued R times from the same state (the base's noise differs each
  time), so each candidate's outcome is a rate over R draws instead of one draw.

Per branch, the critic's choice (argmax Q: what JITI and Full-Guidance execute) is set against a random candidate
(the N outcomes' mean: what random-of-N executes), the worst-Q candidate and the best any candidate reached (the
oracle). Over the branches whose candidates ended differently, the within-state AUC is P(Q(a candidate that ended
elegant) > Q(one of the same state that did not)), ties counting half: 0.5 means the critic cannot tell the
base's candidates apart by how they end, whatever its AUC across episodes. The continuation is sampled (the
base's own noise), so each outcome is one draw of that candidate's chance; the AUC stays an unbiased measure of
how Q orders those chances. With R draws per candidate, every (elegant draw of candidate i, inelegant draw of
candidate j != i) pair of a branch counts once (pair weight e_i (R - e_j)); with R = 1 that is the plain AUC, and
more draws only make it less noisy. The rule rates (critic's choice, random, worst, oracle) become rates of draws.

Every branch also keeps what its candidates were scored from: the critic's state input (F,) and the N normalized
candidate chunks (N, H, D), saved beside the JSON (`branch_inputs_path`). With the outcomes these are labelled
counterfactual data of the base's own candidates, which `critic/branch_ranking.py` trains the critic on. For that
the trunks run on layouts the evaluation never uses: `fixed_layouts=False` draws each init state's layout from its
own seed (as `--env.init_states=false` does in lerobot-eval) instead of LIBERO's fixed init states.
"""

from __future__ import annotations

import json
import logging
from collections import defaultdict
from collections.abc import Callable, Collection, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from lerobot_jiti.atomic import atomic_write
from lerobot_jiti.intervention import SelectionRule, select_candidates

logger = logging.getLogger(__name__)

#: the env verdicts a branch's candidates are compared on
VERDICTS = ("elegant_success", "task_success")
#: permutations of the within-state AUC's test (seeded: the same branches always give the same p)
PERMUTATIONS = 4000


def _pair_weights(good: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """(N, N) weights of a branch's AUC pairs: w_ij = good_i * bad_j for i != j, where good / bad (N,) count each
    candidate's continuations that ended well / not (one draw each: w_ij = 1 exactly when i ended well and j did
    not). A candidate is never paired with itself: its own draws share its Q, so they say nothing of the order."""
    weights = good[:, None].astype(float) * bad[None, :].astype(float)
    np.fill_diagonal(weights, 0.0)
    return weights


def _pooled_auc(q: np.ndarray, weights: list[np.ndarray], rows: list[np.ndarray]) -> np.ndarray:
    """Pooled within-state AUC of P orderings at once: q (P, total candidates) holds each branch's candidates at
    `rows[b]`; weights[b] (n, n) is how much the pair (i ended well, j did not) of that branch counts
    (`_pair_weights`). Ties count half, compared as `ranking.auc` compares them (two failed scores, -inf, tie;
    their difference would be NaN)."""
    wins = np.zeros(q.shape[0])
    total = 0.0
    for weight, index in zip(weights, rows, strict=True):
        values = q[:, index]
        first, second = values[:, :, None], values[:, None, :]
        wins += ((first > second) * weight).sum(axis=(1, 2)) + 0.5 * ((first == second) * weight).sum(axis=(1, 2))
        total += weight.sum()
    return wins / total


def _auc_permutation_p(mixed: list[tuple[np.ndarray, np.ndarray]], seed: int = 0) -> float:
    """Two-sided p of the pooled within-state AUC against Q carrying no information on the outcome: the same
    statistic with each branch's Q values shuffled among its own candidates (PERMUTATIONS times, + 1 / + 1).
    `mixed` holds each branch's (q (n,), pair weights (n, n))."""
    rng = np.random.default_rng(seed)
    sizes = [len(q) for q, _ in mixed]
    starts = np.cumsum([0, *sizes[:-1]])
    rows = [np.arange(start, start + size) for start, size in zip(starts, sizes, strict=True)]
    weights = [weight for _, weight in mixed]
    observed = _pooled_auc(np.concatenate([q for q, _ in mixed])[None], weights, rows)[0]
    shuffled = np.concatenate([rng.permuted(np.tile(q, (PERMUTATIONS, 1)), axis=1) for q, _ in mixed], axis=1)
    null = _pooled_auc(shuffled, weights, rows)
    extreme = np.abs(null - 0.5) >= abs(observed - 0.5) - 1e-12
    return float((extreme.sum() + 1) / (PERMUTATIONS + 1))


@dataclass(frozen=True)
class Continuation:
    """One continuation of a candidate by the base to the episode's end: the env's verdicts there."""

    task_success: bool
    elegant_success: bool
    steps: int  # the episode's length, trunk included
    violated: tuple[str, ...]  # the criteria the episode violated


@dataclass(frozen=True)
class CandidateOutcome:
    """How one candidate of a branch ended: its critic value and the env's verdicts at the episode's end, for
    its first continuation and, with `--repeats R`, the R - 1 further ones in `repeats` (kept apart so that the
    JSON of one-draw results keeps its shape)."""

    index: int  # 0..N-1 in the proposing decision's order (0: the full-mode copy's own default chunk)
    q: float
    task_success: bool  # the first continuation's verdicts, length and violations
    elegant_success: bool
    steps: int
    violated: tuple[str, ...]
    repeats: tuple[Continuation, ...] = ()  # the further continuations from the same state, in the order run

    @property
    def continuations(self) -> tuple[Continuation, ...]:
        """Every continuation of this candidate, the first one first."""
        return (Continuation(self.task_success, self.elegant_success, self.steps, self.violated), *self.repeats)

    def count(self, verdict: str) -> int:
        """How many of its continuations ended with `verdict` (one of VERDICTS) true."""
        return sum(bool(getattr(c, verdict)) for c in self.continuations)


@dataclass(frozen=True)
class Branch:
    """The N candidates proposed at one state (task, init state, env step) and how each ended."""

    task: str
    init_state: int
    step: int
    outcomes: tuple[CandidateOutcome, ...]


def _pick(q: np.ndarray, rule: SelectionRule) -> int:
    """The candidate `rule` executes, by the policy's own NaN-safe selection (`intervention.select_candidates`)."""
    index, _ = select_candidates(torch.as_tensor(q, dtype=torch.float32)[None], rule)
    return int(index[0])


def _held_out_draws(branches: list[Branch], verdict: str) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """For every branch continued R >= 2 times and every draw r of it: (the candidates' outcomes in draw r (N,),
    each candidate's rate over its OTHER R - 1 draws (N,)), the pair both leave-one-draw-out figures below read."""
    for branch in branches:
        draws = [o.continuations for o in branch.outcomes]
        if min(map(len, draws)) < 2:
            continue
        counts = np.array([o.count(verdict) for o in branch.outcomes], dtype=float)
        for r in range(len(draws[0])):
            ended = np.array([float(bool(getattr(c[r], verdict))) for c in draws])
            yield ended, (counts - ended) / (len(draws[0]) - 1)


def _auc_of_other_draws(branches: list[Branch], verdict: str) -> float | None:
    """How well one draw's outcomes can be ordered at all, from branches continued R >= 2 times: the pooled
    within-state AUC of each candidate's rate over its OTHER R - 1 draws as the score, against draw r, over every
    r. A critic that knew each candidate's chance exactly would score about this much on one-draw labels (a
    little more: R - 1 draws estimate the chance with noise and ties), so it bounds what a held-out one-draw AUC
    can show. None without repeated branches or pairs."""
    wins = total = 0.0
    for ended, others in _held_out_draws(branches, verdict):
        weights = _pair_weights(ended, 1 - ended)
        if weights.sum() > 0:
            wins += float(_pooled_auc(others[None], [weights], [np.arange(len(ended))])[0]) * weights.sum()
            total += weights.sum()
    return float(wins / total) if total else None


def other_draws_choice(branches: list[Branch], verdict: str) -> float | None:
    """What choosing by the candidates' chances would reach, from branches continued R >= 2 times: the rate of
    draw r of the candidate with the best rate over its OTHER R - 1 draws (tied candidates averaged), over every
    r and branch. Held out, so unbiased for that rule; against `random_choice` it is a lower bound on the gain of
    a critic that knew every candidate's chance (R - 1 draws estimate the chances with noise). None without
    repeated branches."""
    rates = [float(ended[others == others.max()].mean()) for ended, others in _held_out_draws(branches, verdict)]
    return float(np.mean(rates)) if rates else None


def _candidate_variance_share(branches: list[Branch], verdict: str) -> float | None:
    """How much of a one-draw outcome's variance within a state is the candidate's doing, from branches continued
    R >= 2 times (an intraclass correlation). One draw's variance within a branch is the variance of the
    candidates' chances p_i plus the draws' own noise, mean p_i (1 - p_i); both are estimated without bias from
    the rates p_hat: noise m = mean(p_hat (1 - p_hat)) R / (R - 1), chances v = var(p_hat) - m / R. Returned:
    sum v / sum (v + m) over the branches. 0: which candidate runs does not change its chance, only the base's
    later noise decides; 1: the candidate decides the outcome; a negative estimate is 0 within the noise. None
    without repeated branches that vary."""
    explained = total = 0.0
    for branch in branches:
        draws = min(len(o.continuations) for o in branch.outcomes)
        if draws < 2 or len(branch.outcomes) < 2:
            continue
        chances = np.array([o.count(verdict) / len(o.continuations) for o in branch.outcomes])
        noise = float(np.mean(chances * (1 - chances))) * draws / (draws - 1)
        spread = float(chances.var(ddof=1)) - noise / draws
        explained += spread
        total += spread + noise
    return explained / total if total > 0 else None


def branch_statistics(branches: list[Branch]) -> dict[str, Any]:
    """Per task and overall, for each verdict: the outcome rate of the critic's choice, of a random candidate,
    of the base's own chunk (candidate 0: what the base executes there, JITI's reference; a random candidate's
    equal in expectation unless the others' noise is scaled), of the worst-Q one and of the best reachable
    (oracle), the branches whose candidates ended differently, and
    the within-state AUC over them (pooled over every elegant / inelegant pair of the same branch; also the mean
    of the branches' own AUCs, and its two-sided permutation p against a Q that carries no information on the
    outcome); where candidates were continued several times, `auc_of_other_draws` (`_auc_of_other_draws`: how far
    one draw's outcomes can be ordered at all), `other_draws_choice` (the rate of choosing by the candidates'
    chances) and `candidate_variance_share` (`_candidate_variance_share`: how much of the outcome within a state
    the candidate decides); and the median spread of Q (max - min) among one state's candidates."""
    groups: dict[str, list[Branch]] = defaultdict(list)
    for branch in branches:
        groups[branch.task].append(branch)
    groups["overall"] = list(branches)
    result = {}
    for name, members in groups.items():
        ranges = [float(np.ptp(q)) for q in (np.array([o.q for o in b.outcomes], dtype=float) for b in members)
                  if np.isfinite(q).all()]
        # how far apart Q puts one state's candidates: set it against how much Q moves between states
        figures: dict[str, Any] = {"branches": len(members),
                                   "q_range_within_state_median": float(np.median(ranges)) if ranges else None}
        for verdict in VERDICTS:
            chosen, own, worst, mean, oracle, aucs, pairs, mixed = [], [], [], [], [], [], [], []
            for branch in members:
                q = np.array([o.q for o in branch.outcomes], dtype=float)
                good = np.array([o.count(verdict) for o in branch.outcomes], dtype=float)
                draws = np.array([len(o.continuations) for o in branch.outcomes], dtype=float)
                ended = good / draws  # each candidate's rate (0 or 1 with one draw)
                chosen.append(ended[_pick(q, SelectionRule.BEST)])
                own.append(ended[0])  # candidate 0 is the base's default chunk (decision.decide_chunk)
                worst.append(ended[_pick(q, SelectionRule.WORST)])
                mean.append(ended.mean())
                oracle.append(ended.max())
                weights = _pair_weights(good, draws - good)
                if weights.sum() > 0:
                    finite = np.where(np.isfinite(q), q, -np.inf)  # a failed score ranks last, as in selection
                    aucs.append(float(_pooled_auc(finite[None], [weights], [np.arange(len(q))])[0]))
                    pairs.append(float(weights.sum()))
                    mixed.append((finite, weights))
            figures[verdict] = {
                "critic_choice": float(np.mean(chosen)) if chosen else None,
                "random_choice": float(np.mean(mean)) if mean else None,
                "base_chunk": float(np.mean(own)) if own else None,
                "worst_choice": float(np.mean(worst)) if worst else None,
                "oracle": float(np.mean(oracle)) if oracle else None,
                "mixed_branches": len(aucs),
                "auc_within_state": float(np.average(aucs, weights=pairs)) if aucs else None,
                "auc_within_state_mean": float(np.mean(aucs)) if aucs else None,
                "auc_within_state_p": _auc_permutation_p(mixed) if mixed else None,
            }
            if any(len(o.continuations) > 1 for b in members for o in b.outcomes):  # absent in one-draw results
                figures[verdict]["auc_of_other_draws"] = _auc_of_other_draws(members, verdict)
                figures[verdict]["other_draws_choice"] = other_draws_choice(members, verdict)
                figures[verdict]["candidate_variance_share"] = _candidate_variance_share(members, verdict)
        result[name] = figures
    return result


def _load(policy_path: Path, overrides: list[str]):
    """A jiti checkpoint with `overrides` (validated as on the command line) and the processors lerobot-eval
    builds for it."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies import make_pre_post_processors

    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    config = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=overrides)
    policy = JitiPolicy.from_pretrained(policy_path, config=config).eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=config, pretrained_path=str(policy_path),
        preprocessor_overrides={"device_processor": {"device": str(config.device)}})
    return policy, preprocessor, postprocessor


def branch_key(task: str, init_state: int, step: int) -> str:
    """The name of one branch's tensors in the inputs file: `<task>/<init state>/<step>`."""
    return f"{task}/{init_state}/{step}"


def candidate_spread(candidates: torch.Tensor) -> float:
    """How far one state's candidates (N, H, D) stray from the base's own chunk (candidate 0): the mean absolute
    difference of candidates 1..N-1 from it, in the base's normalized action units (0: every candidate is the
    base's chunk, so which one runs cannot change the outcome)."""
    return float((candidates[1:] - candidates[:1]).abs().mean())


def branch_inputs_path(output: Path) -> Path:
    """Where a branching result at `output` keeps its branches' critic inputs: `<output stem>.inputs.safetensors`,
    holding `<branch_key>/features` (F,) and `<branch_key>/candidates` (N, H, D) for every branch."""
    return Path(output).with_suffix(".inputs.safetensors")


class _Episode:
    """N copies of one task's simulation, reset together to one init state and stepped together, observed as
    lerobot-eval does (`preprocess_observation`, the task's description, the env's processors, then the policy's)."""

    def __init__(self, env_config, task_name: str, copies: int, env_processors):
        from lerobot_jiti.envs.libero_elegant.env import make_libero_elegant_env

        kwargs = dict(env_config.gym_kwargs, stats_dir=None)
        self.envs = [make_libero_elegant_env(task_name, episode_index=0, n_envs=1,
                                             camera_name=env_config.camera_name, init_states=env_config.init_states,
                                             episode_length=env_config.episode_length,
                                             control_mode=env_config.control_mode,
                                             camera_name_mapping=env_config.camera_name_mapping, **kwargs)
                     for _ in range(copies)]
        self.task_name = task_name
        self.env_preprocessor, self.env_postprocessor = env_processors
        self.raw: list[dict] = []
        self.done = np.zeros(copies, bool)
        self.infos: list[dict | None] = [None] * copies

    def reset(self, init_state: int) -> None:
        """Every copy to LIBERO init state `init_state` (building the envs is slow, so one _Episode serves them all)."""
        self.raw = []
        for env in self.envs:
            env.init_state_id = init_state  # LeRobot's LiberoEnv moves on to the next init state at each reset
            observation, _ = env.reset()
            self.raw.append(observation)
        self.done[:] = False
        self.infos = [None] * len(self.envs)

    def observation(self, preprocessor) -> dict[str, Any]:
        from lerobot.envs import preprocess_observation

        stacked = {key: np.stack([raw[key] for raw in self.raw]) for key in self.raw[0]}
        observation = preprocess_observation(stacked)
        observation["task"] = [env.task_description for env in self.envs]
        return preprocessor(self.env_preprocessor(observation))

    def env_actions(self, normalized: torch.Tensor, postprocessor) -> np.ndarray:
        """(B, D) normalized policy actions -> the (B, D) env actions lerobot-eval would send."""
        from lerobot.utils.constants import ACTION

        action = self.env_postprocessor({ACTION: postprocessor(normalized)})[ACTION]
        return action.to("cpu").numpy()

    def step(self, actions: np.ndarray) -> None:
        """One step of every copy still running (a finished copy keeps its last observation and verdict)."""
        for i, env in enumerate(self.envs):
            if self.done[i]:
                continue
            observation, _, terminated, truncated, info = env.step(actions[i])
            self.raw[i] = observation
            if terminated or truncated:
                self.done[i] = True
                self.infos[i] = info

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _same_observation(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[key], b[key]) for key in a)


def run_branching(policy_path: Path, suite: str, task_ids: list[int], init_states: list[int],
                  branch_steps: list[int], num_candidates: int | None = None, seed: int = 1000,
                  episode_length: int | None = None, device: str = "cpu", done: Collection[tuple[str, int]] = (),
                  on_trunk: Callable[[str, int, list[Branch], dict[str, torch.Tensor]], None] | None = None,
                  fixed_layouts: bool = True, repeats: int = 1,
                  candidate_noise_scale: float | None = None) -> list[Branch]:
    """Branch every (task, init state) not in `done` at each of `branch_steps` (see the module docstring), calling
    `on_trunk(task, init_state, its branches, their critic inputs by branch_key)` after each; `episode_length`
    replaces the tasks' own step limits (None keeps them); `fixed_layouts=False` lays each init state out from its
    own seed instead of LIBERO's fixed init states; `repeats` continues every candidate that many times;
    `candidate_noise_scale` replaces the checkpoint's spread of the proposed candidates' noise (None keeps it:
    candidate 0 and the trunk are the base's own either way, so runs that differ only in it share their states)."""
    from lerobot.envs import make_env_pre_post_processors

    from lerobot_jiti.envs.libero_elegant.configuration import LiberoElegantEnvConfig
    from lerobot_jiti.envs.libero_elegant.tasks import suite_tasks

    tasks = [task.name for _, task in suite_tasks(suite, task_ids)]  # refuses unknown suites and ids first
    if repeats < 1:
        raise ValueError(f"--repeats must be at least 1 (continuations per candidate), got {repeats}: use 1 (one "
                         "draw per candidate) or more (its outcome becomes a rate over that many draws)")
    common = [f"--seed={seed}", f"--device={device}", "--critic_errors=raise"]
    base, preprocessor, postprocessor = _load(policy_path, [*common, "--mode=off", "--num_candidates=1"])
    proposing_flags = [*common, "--mode=full", "--selection=best"]
    if num_candidates is not None:
        proposing_flags.append(f"--num_candidates={num_candidates}")
    if candidate_noise_scale is not None:
        proposing_flags.append(f"--candidate_noise_scale={candidate_noise_scale}")
    proposing, _, _ = _load(policy_path, proposing_flags)
    copies = proposing.config.num_candidates
    chunk = base.config.n_action_steps
    off_grid = [step for step in branch_steps if step <= 0 or step % chunk]
    if off_grid:
        raise ValueError(f"--branch_steps {off_grid} are not decision steps of this checkpoint: it decides every "
                         f"{chunk} env steps, so use positive multiples of {chunk} (e.g. {chunk * 5},{chunk * 12})")
    env_config = LiberoElegantEnvConfig(task=suite, obs_type="state", episode_length=episode_length,
                                        init_states=fixed_layouts)
    env_processors = make_env_pre_post_processors(env_cfg=env_config, policy_cfg=base.config)
    branches: list[Branch] = []
    jobs = {name: [s for s in init_states if (name, s) not in done] for name in tasks}
    torch.manual_seed(seed)
    progress = tqdm(total=sum(map(len, jobs.values())), desc="trunks x branches", unit="trunk")
    for task_name, states in jobs.items():
        if not states:
            continue
        # one trunk and N copies per task, reset to each init state in turn (building LIBERO is the slow part)
        trunk = _Episode(env_config, task_name, 1, env_processors)
        copies_episode = _Episode(env_config, task_name, copies, env_processors)
        try:
            for init_state in states:
                found, inputs = _branch_trunk(trunk, copies_episode, init_state, base, proposing, preprocessor,
                                              postprocessor, branch_steps, repeats)
                branches.extend(found)
                if on_trunk is not None:
                    on_trunk(task_name, init_state, found, inputs)
                progress.update()
        finally:
            trunk.close()
            copies_episode.close()
    progress.close()
    return branches


def _branch_trunk(trunk: _Episode, copies: _Episode, init_state: int, base, proposing, preprocessor, postprocessor,
                  branch_steps: list[int], repeats: int = 1) -> tuple[list[Branch], dict[str, torch.Tensor]]:
    """The branches of one trunk (the episodes' task at `init_state`), at every branch step it reaches, each
    candidate continued `repeats` times, and their critic inputs (`<branch_key>/features` (F,),
    `<branch_key>/candidates` (N, H, D))."""
    task_name = trunk.task_name
    actions, observations, proposals = _run_trunk(trunk, init_state, base, proposing, preprocessor, postprocessor,
                                                  max(branch_steps), set(branch_steps))
    found, inputs = [], {}
    for step in sorted(branch_steps):
        if step not in proposals:
            logger.info("%s init state %d ended at step %d, before branch step %d", task_name, init_state,
                        len(actions), step)
            continue
        candidates, scores, features = proposals[step]
        inputs[f"{branch_key(task_name, init_state, step)}/features"] = features
        inputs[f"{branch_key(task_name, init_state, step)}/candidates"] = candidates
        # draw r of every candidate: (info, steps) per copy; each run draws the base's noise afresh
        draws = [[_continuation(info, steps) for info, steps in
                  _run_branch(copies, init_state, base, preprocessor, postprocessor, actions[:step],
                              observations[step], candidates)] for _ in range(repeats)]
        found.append(Branch(task_name, init_state, step, tuple(
            CandidateOutcome(i, float(scores[i]), first.task_success, first.elegant_success, first.steps,
                             first.violated, tuple(draw[i] for draw in draws[1:]))
            for i, first in enumerate(draws[0]))))
    return found, inputs


def _continuation(info: dict, steps: int) -> Continuation:
    """The verdicts of a copy's final env info (and its episode length)."""
    return Continuation(bool(info["task_success"]), bool(info["elegant_success"]), steps,
                        tuple(sorted({v["criterion"] for v in info["violations"]})))


def _run_trunk(trunk: _Episode, init_state: int, base, proposing, preprocessor, postprocessor, last_step: int,
               branch_steps: set[int]):
    """The base alone on one copy up to `last_step`: its env actions, the raw observation before each step, and
    the full-mode copy's (candidates (N, H, D) normalized, scores (N,), critic input (F,)) at each branch step
    reached."""
    trunk.reset(init_state)
    base.reset()
    proposing.reset()
    actions, observations, proposals = [], [], {}
    for step in range(last_step + 1):
        if trunk.done[0]:
            break
        observations.append(dict(trunk.raw[0]))
        observation = trunk.observation(preprocessor)
        with torch.inference_mode():
            normalized = base.select_action(dict(observation))
            proposing.select_action(dict(observation))  # keeps its observation history; its choice is not executed
        if step in branch_steps:
            decision = proposing.last_decision
            proposals[step] = (decision.candidates[0].clone(), decision.scores[0].clone().numpy(),
                               decision.features[0].clone())
        if step == last_step:
            break
        action = trunk.env_actions(normalized, postprocessor)
        actions.append(action[0])
        trunk.step(action)
    return actions, observations, proposals


def _run_branch(episode: _Episode, init_state: int, base, preprocessor, postprocessor, trunk_actions: list[np.ndarray],
                trunk_observation: dict, candidates: torch.Tensor) -> list[tuple[dict, int]]:
    """Every copy replays `trunk_actions`, copy i executes candidate i, then the base continues all copies to the
    end; each copy's final info and episode length."""
    episode.reset(init_state)
    for action in trunk_actions:
        episode.step(np.repeat(action[None], len(episode.envs), axis=0))
    if episode.done.any() or not all(_same_observation(raw, trunk_observation) for raw in episode.raw):
        raise RuntimeError(
            f"replaying the trunk's {len(trunk_actions)} actions did not reproduce its state at init state "
            f"{init_state}: the simulation is not deterministic here (another mujoco / hf-libero than the "
            "`libero` extra pins?), so the candidates would not start from the same state"
        )
    base.reset()
    steps = len(trunk_actions)
    horizon = candidates.shape[1]
    while not episode.done.all():
        observation = episode.observation(preprocessor)
        with torch.inference_mode():
            normalized = base.select_action(dict(observation))  # from the branch on: its history, its chunks
        offset = steps - len(trunk_actions)
        if offset < horizon:
            normalized = candidates[:, offset]  # copy i executes candidate i's rows first
        episode.step(episode.env_actions(normalized, postprocessor))
        steps += 1
    return [(info, int(env._steps)) for info, env in zip(episode.infos, episode.envs, strict=True)]


def to_markdown(result: dict[str, Any]) -> str:
    """The statistics as tables: elegant and task success by choice rule, and the within-state AUC."""
    settings = result["settings"]
    draws = settings.get("repeats", 1)
    continued = f", each continued {draws} times (rates over the draws)" if draws > 1 else ""
    if "candidate_noise_scale" in settings:
        continued += (f", candidates 1-{result['candidates'] - 1} from {settings['candidate_noise_scale']} times the "
                      "base's noise")
    lines = [f"Branching check: {result['candidates']} candidates per branch{continued}, {len(result['trunks'])} "
             f"trunks (task, init state), branch steps {settings['branch_steps']}, seed {settings['seed']}.", ""]
    for verdict in VERDICTS:
        lines += [f"**{verdict}** (rate of the candidate each rule executes; AUC over branches whose candidates "
                  "ended differently):", "",
                  "| task | branches | critic (argmax Q) | random | base's chunk | worst Q | oracle | mixed branches | "
                  "AUC within state (permutation p) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for task, figures in result["statistics"].items():
            f = figures[verdict]
            cell = lambda value: "-" if value is None else f"{value:.2f}"  # noqa: E731
            lines.append(f"| {task} | {figures['branches']} | {cell(f['critic_choice'])} | {cell(f['random_choice'])} | "
                         f"{cell(f.get('base_chunk'))} | {cell(f['worst_choice'])} | {cell(f['oracle'])} | "
                         f"{f['mixed_branches']} | {cell(f['auc_within_state'])} ({cell(f['auc_within_state_p'])}) |")
        lines.append("")
        for key, text in (("auc_of_other_draws", "Within-state AUC of each candidate's rate over its other draws, "
                            "against one draw (how far one draw's outcomes can be ordered at all)"),
                          ("other_draws_choice", "Rate of the candidate with the best rate over its other draws, "
                           "on the held-out draw (choosing by the candidates' chances; set against random)"),
                          ("candidate_variance_share", "Share of a one-draw outcome's variance within a state that "
                           "the candidate decides (0: only the base's later noise)")):
            values = {task: figures[verdict].get(key) for task, figures in result["statistics"].items()}
            if any(value is not None for value in values.values()):
                lines += [f"{text}: " + ", ".join(f"{task} {'-' if value is None else format(value, '.2f')}"
                                                 for task, value in values.items()) + ".", ""]
    lines.append("Median spread of Q among one state's candidates (max - min): " + ", ".join(
        f"{task} {'-' if f['q_range_within_state_median'] is None else format(f['q_range_within_state_median'], '.3f')}"
        for task, f in result["statistics"].items()) + ".")
    return "\n".join(lines) + "\n"


def _without_policy(settings: dict[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in settings.items() if key != "policy"}


def base_fingerprint(policy_path: Path) -> str:
    """`weights_fingerprint` of the base a jiti checkpoint wraps (its embedded copy, else its base_policy_path):
    the identity of the base whose features a branching result records."""
    from lerobot_jiti.critic.feature_cache import weights_fingerprint
    from lerobot_jiti.policies.jiti.base_loading import EMBEDDED_BASE_DIR, resolve_checkpoint_folder
    from lerobot_jiti.policies.jiti.checkpoint_io import read_jiti_config

    embedded = Path(policy_path) / EMBEDDED_BASE_DIR
    if embedded.is_dir():
        return weights_fingerprint(embedded)
    config = read_jiti_config(Path(policy_path))
    return weights_fingerprint(resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision))


def read_branch_result(path: Path, fingerprint: str, option: str) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """A `lerobot-jiti-report branch --output` result and its critic inputs (by `branch_key`), read for a critic
    over the base `fingerprint` (`base_fingerprint`). Refused, each refusal starting with `option` (the flag that
    named the file): a missing file, a JSON that is no branching result, no inputs beside it (written before
    branching recorded them), another base."""
    from safetensors.torch import load_file

    if not path.is_file():
        raise FileNotFoundError(f"{option} {path} does not exist: give the --output JSON of `lerobot-jiti-report branch`")
    try:
        result = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{option} {path} is not a `lerobot-jiti-report branch` result (not JSON: {err})") from None
    if not isinstance(result, dict) or not {"settings", "trunks", "branches"} <= result.keys():
        raise ValueError(f"{option} {path} is not a `lerobot-jiti-report branch` result (it holds no settings, "
                         "trunks and branches)")
    inputs_file = branch_inputs_path(path)
    if not inputs_file.is_file():
        raise ValueError(f"{option} {path} has no critic inputs beside it ({inputs_file.name}): it was written before "
                         "branching recorded them; run `lerobot-jiti-report branch` again")
    if result.get("base_fingerprint") != fingerprint:
        raise ValueError(f"{option} {path} was branched over another base policy (weights "
                         f"{str(result.get('base_fingerprint'))[:12]}, this critic's base {fingerprint[:12]}): its "
                         "candidates and features mean nothing to this critic; branch with a checkpoint of this base")
    return result, load_file(inputs_file)


def _result(settings: dict[str, Any], fingerprint: str, trunks: list[list], branches: list[Branch]) -> dict[str, Any]:
    return {"settings": settings, "base_fingerprint": fingerprint,
            "candidates": len(branches[0].outcomes) if branches else None,
            "trunks": trunks, "statistics": branch_statistics(branches),
            "branches": [asdict(branch) for branch in branches]}


def _read_continuation(record: dict) -> Continuation:
    return Continuation(record["task_success"], record["elegant_success"], record["steps"], tuple(record["violated"]))


def read_branches(records: list[dict]) -> list[Branch]:
    """The `branches` of a branching result's JSON as Branch objects (one-draw results have no `repeats`)."""
    return [Branch(r["task"], r["init_state"], r["step"], tuple(
        CandidateOutcome(o["index"], o["q"], o["task_success"], o["elegant_success"], o["steps"], tuple(o["violated"]),
                         tuple(_read_continuation(c) for c in o.get("repeats", ())))
        for o in r["outcomes"])) for r in records]


def branching_check(policy_path: Path, suite: str, task_ids: list[int], init_states: list[int],
                    branch_steps: list[int], num_candidates: int | None = None, seed: int = 1000,
                    episode_length: int | None = None, output: Path | None = None,
                    fixed_layouts: bool = True, repeats: int = 1,
                    candidate_noise_scale: float | None = None) -> dict[str, Any]:
    """Run the branches and summarize them (the `lerobot-jiti-report branch` result).

    With `output`, the JSON (and its Markdown table, .md) and the branches' critic inputs
    (`branch_inputs_path(output)`) are rewritten atomically after every trunk, and a run started again with the
    same settings continues after the trunks it holds (one trunk of work lost at most).
    """
    from safetensors.torch import load_file, save_file

    from lerobot_jiti.atomic import write_result

    if not (policy_path / "config.json").is_file():
        raise FileNotFoundError(f"--policy.path {policy_path} is not a checkpoint folder (no config.json)")
    settings = {"policy": str(policy_path.resolve()), "suite": suite, "seed": seed, "branch_steps": sorted(branch_steps),
                "num_candidates": num_candidates, "episode_length": episode_length}
    if not fixed_layouts:  # absent for LIBERO's fixed init states, so results written before the option still match
        settings["fixed_layouts"] = False
    if repeats != 1:  # absent for one draw, likewise
        settings["repeats"] = repeats
    if candidate_noise_scale is not None:  # absent where the checkpoint's own applies, likewise
        settings["candidate_noise_scale"] = candidate_noise_scale
    from lerobot_jiti.critic.feature_cache import weights_fingerprint

    fingerprint, checkpoint = base_fingerprint(policy_path), weights_fingerprint(policy_path)
    trunks: list[list] = []
    branches: list[Branch] = []
    inputs: dict[str, torch.Tensor] = {}
    if output is not None and output.is_file():
        earlier = json.loads(output.read_text())
        # the checkpoint is known by its weights, not its path: a run restored into another folder continues
        if _without_policy(earlier.get("settings", {})) != _without_policy(settings):
            raise ValueError(f"{output} holds a branching run with other settings ({earlier.get('settings')}); "
                             "pass another --output to start a new one, or the same settings to continue it")
        if earlier.get("checkpoint_fingerprint", checkpoint) != checkpoint:
            raise ValueError(f"{output} was branched with other weights (critic or base) than {policy_path} holds "
                             "now: pass another --output to start a new run")
        trunks, branches = earlier["trunks"], read_branches(earlier["branches"])
        if branch_inputs_path(output).is_file():
            inputs = load_file(branch_inputs_path(output))
        logger.info("%s: continuing after its %d trunks", output, len(trunks))

    def save() -> dict[str, Any]:
        result = dict(_result(settings, fingerprint, trunks, branches), checkpoint_fingerprint=checkpoint)
        if output is not None:
            if inputs:  # first, so that the JSON never names a branch whose inputs are not on disk
                atomic_write(branch_inputs_path(output),
                             lambda tmp: save_file({k: v.contiguous() for k, v in inputs.items()}, str(tmp)))
            write_result(output, result, to_markdown(result))
        return result

    def keep(task: str, init_state: int, new: list[Branch], new_inputs: dict[str, torch.Tensor]) -> None:
        trunks.append([task, init_state])
        branches.extend(new)
        inputs.update(new_inputs)
        save()

    run_branching(policy_path, suite, task_ids, init_states, branch_steps, num_candidates, seed, episode_length,
                  done={(task, init_state) for task, init_state in trunks}, on_trunk=keep, fixed_layouts=fixed_layouts,
                  repeats=repeats, candidate_noise_scale=candidate_noise_scale)
    return save()  # also when every trunk was done before: the statistics of this release


def recorded_critic_input(policy, features: torch.Tensor, step: int) -> torch.Tensor:
    """(1, F') the input of `policy`'s critic at a recorded branch state from its recorded (1, F) features, the
    proposing checkpoint's critic input. A critic that also reads the elapsed time (`critic_time_scale`) over
    features recorded without it gets the branch step appended as at that decision (the trunk had executed `step`
    steps since reset); any other input is the critic's own as recorded."""
    if features.shape[1] == policy.features.dim and policy.critic.feature_dim == policy.features.dim + 1:
        return policy.features.critic_input(features, torch.tensor([float(step)]))
    return features


def rescore_branches(policy_path: Path, sources: list[Path], output: Path | None = None) -> dict[str, Any]:
    """The statistics of recorded branching runs (`sources`, each with its critic inputs; run with the same
    settings, e.g. one per task group) together, under another checkpoint's critic, without simulating anything:
    the outcomes do not depend on the critic (the base ran the trunk and finished every copy, the candidates came
    from its noise; the critic only scored them), so scoring the recorded inputs again is exact. How a critic
    trained on branching data is checked on branches it never saw."""
    from lerobot_jiti.atomic import write_result

    if not (Path(policy_path) / "config.json").is_file():
        raise FileNotFoundError(f"--policy.path {policy_path} is not a checkpoint folder (no config.json)")
    fingerprint = base_fingerprint(policy_path)
    settings, trunks, recorded, inputs = None, [], [], {}
    for source in map(Path, sources):
        earlier, source_inputs = read_branch_result(source, fingerprint, "--rescore")
        if settings is not None and earlier["settings"] != settings:
            raise ValueError(f"--rescore {source} was branched with other settings than {sources[0]}: rescore "
                             "runs of one setting together")
        settings = earlier["settings"]
        trunks += earlier["trunks"]
        recorded += read_branches(earlier["branches"])
        inputs.update(source_inputs)
    policy, _, _ = _load(Path(policy_path), ["--device=cpu", "--critic_errors=raise"])
    branches = []
    for branch in recorded:
        key = branch_key(branch.task, branch.init_state, branch.step)
        features = recorded_critic_input(policy, inputs[f"{key}/features"][None].float(), branch.step)
        with torch.inference_mode():
            q = policy.critic.score(features, inputs[f"{key}/candidates"][None])[0]
        branches.append(Branch(branch.task, branch.init_state, branch.step, tuple(
            replace(o, q=float(value)) for o, value in zip(branch.outcomes, q.tolist(), strict=True))))
    settings = dict(settings, policy=str(Path(policy_path).resolve()),
                    rescored_from=[str(Path(source).resolve()) for source in sources])
    result = _result(settings, fingerprint, trunks, branches)
    if output is not None:
        write_result(output, result, to_markdown(result))
    return result
