"""`JitiPolicy`: a frozen LeRobot base policy + an Elegance Critic + Just-in-Time Intervention.

Paper: "Beyond Success: Refining Elegant Robot Manipulation from Mixed-Quality Data via Just-in-Time
Intervention" (CVPR 2026).

At every new-chunk decision (the base's action queue is empty) the policy encodes the observation once, draws
the decision's noise from per-episode streams and hands both to `decision.decide_chunk`, which scores the base's
own chunk, asks the trigger (|q_0 - mean(last k)| > tau, or always in full mode) and, where it fires, samples
N - 1 more candidates and picks one by `selection`. The `Decision` is recorded once in the episode statistics and
kept as `last_decision`; its chunk's H = n_action_steps rows are queued and executed one per `select_action`,
exactly like the base would. The base is never part of this module's parameters or state dict: it is loaded from
`base_policy_path`, frozen, kept in eval mode, and moved with the wrapper by `_apply`.

Who does what: `critic_features.py` (the critic's state features), `decision.py` (one decision),
`training_data.py` (lerobot-train batches -> chunk transitions), `checkpoint_io.py` (config and weights files),
`episode_log.py` (per-episode statistics on disk).
"""

import logging
import time
import weakref
from collections import deque
from pathlib import Path
from typing import Any

import torch
from huggingface_hub import ModelCard
from huggingface_hub.constants import SAFETENSORS_SINGLE_FILE
from lerobot.configs import PreTrainedConfig
from lerobot.policies import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_jiti.critic.branch_ranking import BranchGroups, ranking_loss, read_branch_groups
from lerobot_jiti.critic.calql import CalQL
from lerobot_jiti.critic.feature_cache import weights_fingerprint
from lerobot_jiti.critic.networks import EleganceCritic
from lerobot_jiti.intervention import DefaultChunk, InterventionController, JitiMode, SelectionRule
from lerobot_jiti.policies.jiti.base_loading import (
    EMBEDDED_BASE_DIR,
    load_base_policy,
    resolve_checkpoint_folder,
)
from lerobot_jiti.policies.jiti.checkpoint_io import (
    check_safetensors,
    check_same_critic_definition,
    critic_checkpoint_weights,
    load_critic_state,
    read_jiti_config,
    save_checkpoint_extras,
)
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig, JitiSettingsError
from lerobot_jiti.policies.jiti.critic_features import CriticFeatures
from lerobot_jiti.policies.jiti.decision import Decision, DecisionNoise, decide_chunk
from lerobot_jiti.policies.jiti.episode_log import EpisodeLog
from lerobot_jiti.policies.jiti.model_card import build_model_card, find_eval_results
from lerobot_jiti.policies.jiti.training_data import CriticTrainingData
from lerobot_jiti.sampling import CandidateSampler, make_sampler
from lerobot_jiti.sampling.fallback import PerturbationSampler
from lerobot_jiti.sampling.noise_streams import EpisodeNoiseStreams

logger = logging.getLogger(__name__)

#: the observation key under which lerobot-eval and lerobot-rollout pass each row's task description
TASK = "task"


class JitiPolicy(PreTrainedPolicy):
    """Critic-guided Just-in-Time Intervention around any LeRobot policy."""

    config_class = JitiConfig
    name = "jiti"

    def __init__(self, config: JitiConfig, dataset_stats: dict | None = None, dataset_meta: Any = None, **kwargs):
        super().__init__(config)
        config.validate_features()
        config.base_policy_path = _absolute_if_local(config.base_policy_path)
        base = load_base_policy(config.base_policy_path, config.base_policy_revision, str(config.device))
        # Not an nn.Module attribute on purpose: the base is frozen and referenced, never saved or trained.
        object.__setattr__(self, "_base", base)
        self.sampler: CandidateSampler = make_sampler(
            base, config.sampler, config.allow_fallback_sampler, config.perturbation_scale
        )
        if isinstance(self.sampler, PerturbationSampler) and config.candidate_noise_scale != 1.0:
            raise JitiSettingsError(
                f"--policy.candidate_noise_scale={config.candidate_noise_scale} scales the initial noise of a "
                f"stochastic base, but this {base.config.type} base has none: its candidates are the base chunk plus "
                "Gaussian perturbations, whose size is --policy.perturbation_scale; set that instead"
            )
        action_dim = self.sampler.action_dim
        if any(not -action_dim <= dim < action_dim for dim in config.medoid_discrete_dims):
            raise JitiSettingsError(
                f"--policy.medoid_discrete_dims={config.medoid_discrete_dims} must index this {base.config.type} "
                f"base's {action_dim} action dimensions (0 to {action_dim - 1}, or negative from the end)"
            )
        self.features = CriticFeatures(base, self.sampler, config.critic_feature_source, config.critic_time_scale)
        self._fill_in_from_base()
        self.critic = EleganceCritic(
            feature_dim=self.features.input_dim,
            action_dim=self.sampler.action_dim,
            chunk_length=config.critic_chunk_length,
            hidden_dims=config.critic_hidden_dims,
            ensemble_size=config.critic_ensemble_size,
            layer_norm=config.critic_layer_norm,
            refinement=config.critic_refinement,
            state_embedding_dim=config.critic_state_embedding_dim,
            refinement_model=config.critic_refinement_model,
            refinement_tokens=config.critic_refinement_tokens,
        )
        # Cal-QL's training-only state (target critic, auxiliary actor, action box): saved, never used to act.
        self.calql = CalQL(
            self.critic,
            config.calql_settings(),
            actor_hidden_dims=tuple(config.actor_hidden_dims),
            initial_temperature=config.actor_initial_temperature,
        )
        if config.critic_path:  # after Cal-QL exists, so that the checkpoint's training state is loaded too
            load_critic_state(self.critic, self.calql, critic_checkpoint_weights(config.critic_path, config))
        # Critic training data, prepared only when lerobot-train hands over the dataset.
        self.training_data: CriticTrainingData | None = None
        self.branch_groups: BranchGroups | None = None  # the within-state ranking data, only when training
        if dataset_meta is not None:
            self.training_data = CriticTrainingData(config, base.config, self.features, dataset_meta, self.calql.box)
            self._warn_on_degenerate_box()
            if config.branch_data:
                self.branch_groups = self._read_branch_data()
        # Whether the critic holds trained weights (a critic_path, or from_pretrained's load) or is being trained;
        # choosing by an untrained one is warned about at the first decision that does (`_decide`).
        self._critic_weights_loaded = bool(config.critic_path) or dataset_meta is not None
        self.controller = InterventionController(JitiMode(config.mode), config.history_window, config.threshold)
        # Per-episode noise streams (see `sampling/noise_streams.py`), seeded by --policy.seed or, when unset,
        # by torch's seed at construction (what `lerobot-eval --seed` sets before building the policy).
        self._noise = EpisodeNoiseStreams(
            torch.initial_seed() if config.seed is None else config.seed, self.sampler.noise_shape
        )
        self.last_decision: Decision | None = None  # the latest decision, for inspection
        self._episode_log = EpisodeLog(config.stats_dir)
        self._warned: set[str] = set()
        self.reset()
        # lerobot-eval never resets after its last rollout: write the episodes still open, and the run's summary,
        # when the policy is released (the end of lerobot-eval or of a script) or, at the latest, at exit. The
        # callback holds only the small log and controller, not the model.
        weakref.finalize(self, self._episode_log.release, self.controller)

    # --- construction helpers ------------------------------------------------------------------------
    @property
    def base(self) -> PreTrainedPolicy:
        """The frozen base policy."""
        return self._base

    def _fill_in_from_base(self) -> None:
        """Fill the config's base-derived fields in, refusing values that contradict this base (a critic
        checkpoint trained on another base, a chunk length the base never executes)."""
        config = self.config
        n_action_steps = self.sampler.n_action_steps
        if config.critic_chunk_length > n_action_steps:
            raise ValueError(
                f"--policy.critic_chunk_length (K={config.critic_chunk_length}) exceeds the base policy's "
                f"n_action_steps ({n_action_steps}): the critic would score rows that never execute. Use "
                f"K <= {n_action_steps}, or a base with n_action_steps >= K."
            )
        for name, actual in (
            ("critic_action_dim", self.sampler.action_dim),
            ("critic_feature_dim", self.features.dim),
            ("n_action_steps", n_action_steps),
        ):
            expected = getattr(config, name)
            if expected is not None and expected != actual:
                raise ValueError(
                    f"this jiti config has {name}={expected}, but the base policy {config.base_policy_path!r} gives "
                    f"{actual}: the critic was trained on another base, or the value was set by hand. Use the base "
                    "it was trained with, train a critic for this base, or leave the field unset."
                )
            setattr(config, name, actual)
        # The wrapper consumes and produces exactly what the base does.
        base_config = self._base.config
        config.input_features = dict(base_config.input_features)
        config.output_features = dict(base_config.output_features)
        config.normalization_mapping = dict(getattr(base_config, "normalization_mapping", {}))

    def _read_branch_data(self) -> BranchGroups:
        """`--policy.branch_data`'s mixed branches, checked against this critic and base (`critic/branch_ranking.py`)."""
        config = self.config
        base_folder = resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision)
        try:
            groups = read_branch_groups(config.branch_data_paths, weights_fingerprint(base_folder),
                                        self.critic.feature_dim, self.critic.action_dim, self.critic.chunk_length)
        except (FileNotFoundError, ValueError) as err:
            raise JitiSettingsError(str(err)) from None
        logger.info("Branch ranking data: %d states whose %d candidates ended differently, %d ordered pairs",
                    groups.num_groups, groups.num_candidates, groups.num_pairs)
        return groups

    def _warn_on_degenerate_box(self) -> None:
        """Say when constant action dimensions make the actor's importance weights meaningless.

        A dimension the dataset never varies gets a 2e-3-wide box, so the uniform density of random chunks
        becomes huge (log U = +6.2 per such entry) and the squashed actor collapses into it: the importance-
        sampled logsumexp is then dominated by these constants, not by Q. Measured on the LIBERO-Elegant
        demos (two constant rotation axes, K = 8): log U = +71.7, actor entropy -72, CQL difference -66.
        """
        constant_entries = self.calql.box.constant_entries()
        constant = int(constant_entries.sum())
        if constant and self.config.policy_samples == "actor":
            logger.warning(
                "%d of %d action-chunk entries never vary in the dataset (constant action dimensions); the "
                "actor's importance-sampled CQL term is degenerate there (log density of random chunks %+.1f). "
                "Consider --policy.policy_samples=base (the frozen base's candidates, no densities).",
                constant, constant_entries.numel(), float(self.calql.box.log_density()),
            )

    # --- nn.Module plumbing --------------------------------------------------------------------------
    def _apply(self, fn, recurse: bool = True):
        """Move/cast the frozen base together with the critic (`.to(device)`, `.float()`, ...)."""
        super()._apply(fn, recurse)
        self._base._apply(fn, recurse)
        return self

    def train(self, mode: bool = True) -> "JitiPolicy":
        """Only the critic trains; the base stays in eval mode (lerobot-train calls .train() every step)."""
        super().train(mode)
        self._base.eval()
        return self

    def get_optim_params(self) -> list[dict]:
        """Parameter groups with the paper's separate learning rates; the frozen base has no parameters here."""
        config = self.config
        groups = [
            {"params": list(self.critic.q_heads.parameters()), "lr": config.optimizer_lr},
            {"params": [p for p in self.critic.refinement.parameters() if p.requires_grad], "lr": config.optimizer_refinement_lr},
        ]
        actor = self.calql.actor
        if actor is not None:
            network = [p for name, p in actor.named_parameters() if name != "log_temperature"]
            groups.append({"params": network, "lr": config.optimizer_actor_lr})
            groups.append({"params": [actor.log_temperature], "lr": config.optimizer_temperature_lr, "weight_decay": 0.0})
        if self.calql.log_alpha_prime is not None:
            groups.append({"params": [self.calql.log_alpha_prime], "lr": config.optimizer_lagrange_lr, "weight_decay": 0.0})
        return groups

    # --- episodes and statistics ---------------------------------------------------------------------
    def reset(self) -> None:
        """Start new episodes: clear action queue, observation history, q history and statistics."""
        self._episode_log.close_batch(self.controller)
        self._action_queue: deque[Tensor] = deque()
        self._step = 0
        self.sampler.reset()
        self._noise.end_episodes()

    @property
    def episode_statistics(self) -> list[dict]:
        """Per-episode JITI statistics: finished episodes, then the ones in progress."""
        return self._episode_log.finished + self._episode_log.rows(self.controller)

    # --- inference -------------------------------------------------------------------------------------
    @torch.no_grad()
    def select_action(self, batch: dict[str, Any], **kwargs: Any) -> Tensor:
        """One action per call, re-deciding (and possibly intervening) whenever the chunk is used up."""
        batch = self._observe(batch, kwargs)
        if not self._action_queue:
            chunk = self._decide(batch)
            self._action_queue.extend(chunk.transpose(0, 1))
        self._step += 1
        return self._action_queue.popleft()

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Any], **kwargs: Any) -> Tensor:
        """The chunk JITI would execute now: (B, H, D) normalized actions, H = `config.n_action_steps` (the base's
        n_action_steps, not its longer chunk_size: the rows past H are never executed, so never scored or chosen
        among). Makes one decision. LeRobot's async policy server slices this to `actions_per_chunk`: with a jiti
        policy use actions_per_chunk <= H (a larger value gets H rows).

        Refused for a critic with the elapsed-time input (`critic_time_scale`): the time it reads is the steps
        executed since `reset()`, which only `select_action` sees; of a chunk returned here the caller may execute
        any number of rows (the async server overlaps and slices them), so the time would be silently wrong."""
        if self.config.critic_time_scale is not None:
            raise ValueError(
                "this jiti critic reads the episode's elapsed steps (critic_time_scale), which predict_action_chunk "
                "cannot know (the caller decides how many of a chunk's rows execute): act through select_action "
                "(lerobot-eval, and lerobot-rollout's synchronous inference), or use a critic trained without "
                "--policy.critic_time_scale"
            )
        return self._decide(self._observe(batch, kwargs))

    def _observe(self, batch: dict[str, Any], kwargs: dict) -> dict[str, Any]:
        """What both inference entry points do first: refuse bad arguments and observations, switch to eval
        mode, and feed the observation to the sampler (which keeps the base's observation history).

        The returned batch keeps the observation's `task`: the noise streams count episodes per task, and a sampler
        with an observation history (diffusion) returns only the stacked history, without it."""
        self._reject_kwargs(kwargs)
        self._check_observation_shapes(batch)
        self.eval()
        observed = self.sampler.observe(_without_action(batch))
        if TASK in batch:
            observed = {**observed, TASK: batch[TASK]}
        return observed

    def _check_observation_shapes(self, batch: dict[str, Any]) -> None:
        """Refuse vector observations (state, environment state) whose size differs from what the base policy
        was trained on (an env whose observation layout changed since the checkpoint was made), instead of a
        matmul error deep in the base's network. Images are not checked: VLA bases resize them themselves."""
        for key, feature in self.base.config.input_features.items():
            value = batch.get(key)
            if not isinstance(value, Tensor) or feature.shape is None or len(feature.shape) != 1:
                continue
            if value.shape[-1] != feature.shape[0]:
                raise ValueError(
                    f"{key} has {value.shape[-1]} values per step but the base policy of this checkpoint was "
                    f"trained on {feature.shape[0]}: the environment's observation layout differs from the training "
                    "data's. Evaluate with the env the checkpoint was trained on, or retrain the base (and critic) "
                    "on data recorded with this env."
                )

    def _reject_kwargs(self, kwargs: dict) -> None:
        if kwargs.get("noise") is not None:
            raise ValueError(
                "jiti draws its own candidate noise (seeded by --policy.seed or lerobot's --seed); do not pass noise"
            )
        rtc_keys = {"inference_delay", "prev_chunk_left_over", "execution_horizon"} & kwargs.keys()
        if rtc_keys:
            raise ValueError(
                "the jiti policy does not support real-time chunking (RTC) yet; run lerobot-rollout with the "
                "synchronous inference engine (drop --inference.type=rtc)"
            )

    def _decide(self, batch: dict[str, Any]) -> Tensor:
        """One new-chunk decision for every batch row: (B, H, D) chunk to execute, recorded once.

        The noise comes from per-episode streams (`sampling/noise_streams.py`): the default chunk of every
        decision is the same whatever the mode, N, the interventions so far or the batch it runs in, so
        variants evaluated with one seed are paired in their noise as well as their initial states.
        """
        started = time.perf_counter()
        selection = SelectionRule(self.config.selection)
        critic_decides = self.controller.mode is JitiMode.JITI or (
            self.controller.mode is JitiMode.FULL and selection.reads_scores)  # the trigger or the choice reads Q
        if not self._critic_weights_loaded and critic_decides:
            self._warn_once("untrained", "No --policy.critic_path and no --policy.path: the Elegance Critic is "
                            "randomly initialised, so its choices are no better than chance. Train one with "
                            "`lerobot-train --policy.type=jiti`.")
        encoding = self.sampler.encode(batch)
        features = None
        if self.controller.mode is not JitiMode.OFF:  # every row's episode has run self._step steps so far
            elapsed = torch.full((encoding.batch_size,), self._step, dtype=torch.float32)
            features = self.features.critic_input(self.features.of_encoding(encoding, batch), elapsed)
        noise = self._decision_noise(batch, encoding.batch_size, selection)
        # without the trigger every decision intervenes (full) or none does (off: the base alone, whatever was saved)
        default_chunk = (DefaultChunk(self.config.default_chunk) if self.controller.mode is JitiMode.JITI
                         else DefaultChunk.BASE)
        decision = decide_chunk(self.sampler, encoding, features, noise, self.controller, self._score, selection,
                                self.config.selection_temperature, default_chunk, self.config.medoid_discrete_dims,
                                self.config.trigger_on_discrete_split)
        if bool(decision.fell_back.any()):
            self._warn_once("nonfinite", "critic scores were all non-finite for some rows; executing the base "
                            "policy's own chunk")
        self.controller.record(self._step, decision.q_default, decision.dq, decision.intervene, decision.chosen_index,
                               decision.chosen_q, decision_ms=(time.perf_counter() - started) * 1000.0)
        self.last_decision = decision
        return decision.chunk

    def _decision_noise(self, batch: dict[str, Any], batch_size: int, selection: SelectionRule) -> DecisionNoise:
        """This decision's noise from every row's stream (started at the first decision after a reset)."""
        device = torch.device(self.config.device)
        if self._noise.batch_size != batch_size:
            self._noise.start_episodes(_episode_tasks(batch, batch_size))
        num_candidates = self.config.num_candidates
        default = self._noise.default_noise(device)  # (B, H_model, D_model)
        # drawn at every decision; scaled after the draw, so a scale changes the spread, never which noise is drawn
        candidates = self.config.candidate_noise_scale * self._noise.candidate_noise(num_candidates - 1, device)
        random_indices = (
            self._noise.random_indices(num_candidates, device)
            if selection is SelectionRule.RANDOM else None
        )
        uniforms = (
            self._noise.selection_uniforms(num_candidates, device)
            if selection is SelectionRule.SOFTMAX else None
        )
        return DecisionNoise(default, candidates, random_indices, uniforms)

    def _score(self, features: Tensor, candidates: Tensor) -> Tensor | None:
        """(B, N) min-ensemble critic values, or None if the critic raised (logged once; with
        `critic_errors="raise"` the error propagates)."""
        try:
            scores = self.critic.score(features, candidates)
        except Exception as err:  # a critic failure must never stop the robot: fall back to the base chunk
            if self.config.critic_errors == "raise":
                raise
            self._warn_once("critic_error", f"critic failed ({type(err).__name__}: {err}); executing base chunks")
            return None
        if not bool(torch.isfinite(scores).all()):
            self._warn_once("nonfinite_q", "critic returned non-finite values; those candidates are never chosen")
        return scores

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            logger.warning(message)

    # --- training (the critic's Cal-QL loss) -----------------------------------------------------------
    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Cal-QL loss of the critic (and of the auxiliary actor) on a batch of chunk transitions, plus, with
        `branch_data`, the within-state ranking loss on a draw of branch states (`critic/branch_ranking.py`).

        The base runs under no_grad (or not at all, with the feature cache); only the critic, the actor, its
        temperature and the optional Lagrange multiplier receive gradients.
        """
        if reduction != "mean":
            raise ValueError(
                "the jiti critic's Cal-QL loss is not per-sample: per-sample weighting (--sample_weighting) "
                "is not supported"
            )
        if self.training_data is None:
            raise RuntimeError(
                "this jiti policy was built without a dataset, so it cannot compute the critic loss: train with "
                "`lerobot-train --policy.type=jiti --dataset.repo_id=...`, which passes the dataset metadata"
            )
        loss, info = self.calql.loss(self.critic, self.training_data.transitions(batch))
        if self.branch_groups is not None:
            groups = self.branch_groups.sample(self.config.branch_ranking_batch_size, self.config.device)
            rank_loss, rank_info = ranking_loss(self.critic(groups.features, groups.candidates), groups.preference,
                                                self.config.branch_ranking_temperature)
            loss = loss + self.config.branch_ranking_weight * rank_loss
            info.update(rank_info)
        return loss, info

    def update(self) -> None:
        """Soft-update the target critic (lerobot-train calls this after every optimizer step)."""
        self.calql.soft_update(self.critic, self.config.target_update_rate)

    # --- save / load -----------------------------------------------------------------------------------
    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """LeRobot's config + weights, then the jiti extras (`checkpoint_io.save_checkpoint_extras`)."""
        super()._save_pretrained(save_directory, state_dict=state_dict)
        save_checkpoint_extras(self.config, save_directory)

    def generate_model_card(
        self,
        dataset_repo_id: str,
        model_type: str,
        license: str | None,
        tags: list[str] | None,
        cfg: Any = None,
        dataset_meta: Any = None,
    ) -> ModelCard:
        """The jiti model card (base policy, dataset, reward scheme, JITI defaults, eval numbers if known)."""
        eval_results = find_eval_results(getattr(cfg, "output_dir", None))
        return build_model_card(self.config, dataset_repo_id, eval_results, license, tags)

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *, config: PreTrainedConfig | None = None, **kwargs):
        """Load a jiti checkpoint (local folder or Hub id); an embedded base policy takes precedence."""
        revision = kwargs.get("revision")
        folder = resolve_checkpoint_folder(str(pretrained_name_or_path), revision, what="jiti checkpoint")
        saved = read_jiti_config(folder)
        if config is None:
            config = saved
        else:  # LeRobot's scripts pass the checkpoint's config with the command line's overrides applied
            check_same_critic_definition(saved, config, folder)
            if config.critic_path != saved.critic_path:
                raise JitiSettingsError(
                    f"--policy.critic_path={config.critic_path} would be silently ignored: {folder} holds critic "
                    "weights of its own, which replace any critic_path's. Remove --policy.critic_path, or wrap the "
                    "base with it instead (--policy.type=jiti --policy.base_policy_path=... --policy.critic_path=...)"
                )
        check_safetensors(folder / SAFETENSORS_SINGLE_FILE)  # a clear error for bad weights before building anything
        if (folder / EMBEDDED_BASE_DIR).is_dir():
            config.base_policy_path = str(folder / EMBEDDED_BASE_DIR)
        kwargs = {k: v for k, v in kwargs.items() if k not in ("revision", "pretrained_name_or_path")}
        # A saved critic_path records where the critic's training started; the checkpoint's own weights replace
        # what it would load, so it is not read (it may name a folder of the machine that trained it) and is kept
        # in the config as that record.
        started_from, config.critic_path = config.critic_path, None
        policy = super().from_pretrained(folder, config=config, strict=True, **kwargs)
        policy.config.critic_path = started_from
        return policy

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        load_critic_state(model.critic, model.calql, Path(model_file))
        model._critic_weights_loaded = True
        return model


def _without_action(batch: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in batch.items() if k != ACTION}


def _absolute_if_local(path: str | None) -> str | None:
    if path is not None and Path(path).expanduser().exists():
        return str(Path(path).expanduser().resolve())
    return path


def _episode_tasks(batch: dict[str, Any], batch_size: int) -> list[str]:
    """Each row's task string (lerobot-eval and lerobot-rollout pass it as `task`), "" where there is none."""
    tasks = batch.get(TASK)
    if isinstance(tasks, str):
        return [tasks] * batch_size
    if isinstance(tasks, (list, tuple)) and len(tasks) == batch_size:
        return [str(task) for task in tasks]
    return [""] * batch_size
