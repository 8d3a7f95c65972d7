"""`JitiPolicy`: a frozen LeRobot base policy + an Elegance Critic + Just-in-Time Intervention.

Paper: "Beyond Success: Refining Elegant Robot Manipulation from Mixed-Quality Data via Just-in-Time
Intervention" (CVPR 2026).

At every new-chunk decision (the base's action queue is empty):

    encoding = sampler.encode(obs)                       # VLM prefix / observation encoding, ONCE
    A_0      = sampler.decode(encoding, noise[:, :1])    # the base's own chunk (B, 1, H, D)
    q_0      = critic(features, A_0[:, :, :K])           # jiti mode only
    intervene = controller.decide(q_0)                   # |q_0 - mean(last k)| > tau, or always (full)
    if any(intervene): A_1..A_{N-1} = sampler.decode(encoding, noise[:, 1:]); pick by `selection`

then the chosen chunk's H = n_action_steps rows are queued and executed one per `select_action`, exactly
like the base would. The base is never part of this module's parameters or state dict: it is loaded from
`base_policy_path`, frozen, kept in eval mode, and moved with the wrapper by `_apply`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
import weakref
from collections import deque
from pathlib import Path
from typing import Any

import torch
from huggingface_hub import ModelCard
from huggingface_hub.constants import CONFIG_NAME, SAFETENSORS_SINGLE_FILE
from lerobot.configs import PreTrainedConfig
from lerobot.policies import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from safetensors import safe_open
from safetensors.torch import load_file
from torch import Tensor

from lerobot_jiti.atomic import atomic_write_text
from lerobot_jiti.critic.calql import CalQL, ChunkTransitions
from lerobot_jiti.critic.feature_cache import CachedFeatures, cache_fingerprint, default_cache_dir, load_or_build
from lerobot_jiti.critic.networks import EleganceCritic
from lerobot_jiti.intervention import InterventionController, JitiMode, SelectionRule, select_candidates
from lerobot_jiti.policies.jiti.base_loading import (
    EMBEDDED_BASE_DIR,
    embed_base_checkpoint,
    refer_to_embedded_base,
    load_base_policy,
    load_processors,
    resolve_checkpoint_folder,
)
from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
from lerobot_jiti.policies.jiti.episode_log import EpisodeLog
from lerobot_jiti.policies.jiti.model_card import build_model_card, find_eval_results
from lerobot_jiti.policies.jiti.training import (
    FrameTable,
    batch_frame_index,
    batch_rewards,
    check_dataset,
    check_dataset_fits_base,
    chunk_action_box,
    next_state_mask,
    read_frame_table,
    split_time,
    without_next_state,
)
from lerobot_jiti.sampling import CandidateSampler, make_sampler
from lerobot_jiti.sampling.noise_streams import EpisodeNoiseStreams
from lerobot_jiti.sampling.observation_features import ObservationSummary

logger = logging.getLogger(__name__)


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
        self._observation_summary = self._make_observation_summary(base)
        feature_dim = self.sampler.feature_dim if self._observation_summary is None else self._observation_summary.feature_dim
        self._check_compatible(feature_dim, self.sampler.action_dim)
        config.critic_feature_dim = feature_dim
        config.critic_action_dim = self.sampler.action_dim
        # The wrapper consumes and produces exactly what the base does.
        config.input_features = dict(base.config.input_features)
        config.output_features = dict(base.config.output_features)
        config.normalization_mapping = dict(getattr(base.config, "normalization_mapping", {}))
        self.critic = EleganceCritic(
            feature_dim=feature_dim,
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
            self._load_critic_weights(config.critic_path)
        # Critic training state, prepared only when lerobot-train hands over the dataset.
        self._frame_table: FrameTable | None = None
        self._feature_cache: CachedFeatures | None = None
        if dataset_meta is not None:
            self._prepare_training(dataset_meta)
        untrained = not config.critic_path and config.pretrained_path is None and dataset_meta is None
        if untrained and config.mode != JitiMode.OFF and config.selection != SelectionRule.RANDOM:
            logger.warning(
                "No --policy.critic_path and no --policy.path: the Elegance Critic is randomly initialised, so "
                "its choices are no better than chance. Train one with `lerobot-train --policy.type=jiti`."
            )
        self.controller = InterventionController(
            JitiMode(config.mode), config.history_window, config.threshold
        )
        # Per-episode noise streams (see `sampling/noise_streams.py`), seeded by --policy.seed or, when unset,
        # by torch's seed at construction (what `lerobot-eval --seed` sets before building the policy).
        self._noise = EpisodeNoiseStreams(
            torch.initial_seed() if config.seed is None else config.seed, self.sampler.noise_shape
        )
        self.last_candidates: Tensor | None = None  # (B, N, H, D) of the latest decision, for inspection
        self.last_scores: Tensor | None = None  # (B, N) critic values of those candidates (None: not scored)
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

    def _make_observation_summary(self, base: PreTrainedPolicy) -> ObservationSummary | None:
        source = self.config.critic_feature_source
        if source == "base" and not self.sampler.provides_features:
            raise ValueError(
                f"--policy.critic_feature_source=base, but the {self.sampler.name} sampler of a "
                f"{base.config.type} base exposes no features; use critic_feature_source=observation or auto"
            )
        if source == "observation" or (source == "auto" and not self.sampler.provides_features):
            return ObservationSummary(base.config.input_features)
        return None

    def _check_compatible(self, feature_dim: int, action_dim: int) -> None:
        config = self.config
        n_action_steps = self.sampler.n_action_steps
        if config.critic_chunk_length > n_action_steps:
            raise ValueError(
                f"--policy.critic_chunk_length (K={config.critic_chunk_length}) exceeds the base policy's "
                f"n_action_steps ({n_action_steps}): the critic would score rows that never execute. Use "
                f"K <= {n_action_steps}, or a base with n_action_steps >= K."
            )
        for name, expected, actual in (
            ("critic_action_dim", config.critic_action_dim, action_dim),
            ("critic_feature_dim", config.critic_feature_dim, feature_dim),
        ):
            if expected is not None and expected != actual:
                raise ValueError(
                    f"this jiti checkpoint's critic was built for {name}={expected}, but the base policy "
                    f"{config.base_policy_path!r} gives {actual}: the critic was trained on another base. "
                    "Use the base it was trained with, or train a critic for this base."
                )

    def _load_critic_weights(self, critic_path: str) -> None:
        """Load the critic of another jiti checkpoint, after checking it fits this base."""
        folder = resolve_checkpoint_folder(critic_path, what="critic checkpoint")
        critic_config = _read_jiti_config(folder)
        mismatches = [
            f"{field}: critic {getattr(critic_config, field)} vs this policy {getattr(self.config, field)}"
            for field in ("critic_chunk_length", "critic_action_dim", "critic_feature_dim", "critic_refinement")
            if getattr(critic_config, field) != getattr(self.config, field)
        ]
        if mismatches:
            raise ValueError(
                f"critic checkpoint {critic_path!r} does not match this base policy ({'; '.join(mismatches)}). "
                "Train a critic for this base, or use the base and K it was trained with."
            )
        self._load_critic_state(folder / SAFETENSORS_SINGLE_FILE)

    def _load_critic_state(self, weights: Path) -> None:
        """Load the `critic.*` tensors of a jiti weights file into the critic, and the Cal-QL training state
        (`calql.*`: target critic, actor, action box, multiplier) when present and built the same way."""
        state = _read_safetensors(weights)
        critic_state = {k.removeprefix("critic."): v for k, v in state.items() if k.startswith("critic.")}
        try:
            self.critic.load_state_dict(critic_state, strict=True)
        except RuntimeError as err:
            raise ValueError(f"critic weights in {weights} do not fit the critic this config builds: {err}") from err
        training_state = {k.removeprefix("calql."): v for k, v in state.items() if k.startswith("calql.")}
        try:
            self.calql.load_state_dict(training_state, strict=True)
        except RuntimeError:
            logger.info("No matching Cal-QL training state in %s: the target critic restarts from the critic", weights)
            self.calql.target_critic.load_state_dict(self.critic.state_dict())

    # --- nn.Module plumbing --------------------------------------------------------------------------
    def _apply(self, fn, recurse: bool = True):
        """Move/cast the frozen base together with the critic (`.to(device)`, `.float()`, ...)."""
        super()._apply(fn, recurse)
        self._base._apply(fn, recurse)
        return self

    def train(self, mode: bool = True) -> JitiPolicy:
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
        """The chunk JITI would execute now: (B, H, D) normalized actions (makes one decision)."""
        return self._decide(self._observe(batch, kwargs))

    def _observe(self, batch: dict[str, Any], kwargs: dict) -> dict[str, Any]:
        """What both inference entry points do first: refuse bad arguments and observations, switch to eval
        mode, and feed the observation to the sampler (which keeps the base's observation history)."""
        self._reject_kwargs(kwargs)
        self._check_observation_shapes(batch)
        self.eval()
        return self.sampler.observe(_without_action(batch))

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
        """One new-chunk decision for every batch row: (B, H, D) chunk to execute.

        The noise comes from per-episode streams (`sampling/noise_streams.py`): the default chunk of every
        decision is the same whatever the mode, N, the interventions so far or the batch it runs in, so
        variants evaluated with one seed are paired in their noise as well as their initial states.
        """
        config = self.config
        started = time.perf_counter()
        encoding = self.sampler.encode(batch)
        batch_size = encoding.batch_size
        device = torch.device(config.device)
        if self._noise.batch_size != batch_size:  # the first decision after a reset (or a new batch)
            self._noise.start_episodes(_episode_tasks(batch, batch_size))
        default_noise = self._noise.default_noise(device)  # (B, H_model, D_model)
        default = self.sampler.decode_default(encoding, default_noise).unsqueeze(1)  # (B, 1, H, D)
        # Drawn at every decision so each row's stream advances alike, intervening or not.
        candidate_noise = self._noise.candidate_noise(config.num_candidates - 1, device)
        selection = SelectionRule(config.selection)
        random_indices = (
            self._noise.random_indices(config.num_candidates, device) if selection is SelectionRule.RANDOM else None
        )
        mode = self.controller.mode
        features = None if mode is JitiMode.OFF else self._features(encoding, batch)

        q_default = None
        if self.controller.needs_critic:
            scores_default = self._score(features, default)
            q_default = torch.full((batch_size,), torch.nan) if scores_default is None else scores_default[:, 0]
        intervene, dq = self.controller.decide(q_default, batch_size)
        chosen = default[:, 0]
        chosen_index = torch.zeros(batch_size, dtype=torch.long)
        chosen_q = q_default
        self.last_candidates, self.last_scores = default, None
        if bool(intervene.any()):
            candidates = torch.cat([default, self.sampler.decode(encoding, candidate_noise)], dim=1)  # (B, N, H, D)
            scores = self._score(features, candidates)
            if scores is None:
                scores = torch.full((batch_size, candidates.shape[1]), torch.nan, device=candidates.device)
            index, fell_back = select_candidates(scores, selection, random_indices)
            if bool(fell_back[intervene.to(fell_back.device)].any()):
                self._warn_once(
                    "nonfinite",
                    "critic scores were all non-finite for some rows; executing the base policy's own chunk",
                )
            index = torch.where(intervene.to(index.device), index, torch.zeros_like(index))
            chosen = candidates[torch.arange(batch_size, device=candidates.device), index]
            chosen_index = index.cpu()
            chosen_q = scores.gather(1, index.unsqueeze(1)).squeeze(1)
            if q_default is None:
                q_default = scores[:, 0]
            self.last_candidates, self.last_scores = candidates, scores
        self.controller.record(self._step, q_default, dq, intervene, chosen_index, chosen_q,
                               decision_ms=(time.perf_counter() - started) * 1000.0)
        return chosen

    def _features(self, encoding, batch: dict[str, Any]) -> Tensor:
        if self._observation_summary is not None:
            return self._observation_summary(batch)
        return encoding.features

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
    def _prepare_training(self, dataset_meta: Any) -> None:
        """Check the dataset, read its per-frame rewards/returns, set the action box, build the feature cache."""
        config = self.config
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        check_dataset(dataset_meta, config.reward_scheme, config.binary_success_key, config.critic_chunk_length)
        check_dataset_fits_base(dataset_meta, self._base.config)
        dataset = LeRobotDataset(dataset_meta.repo_id, root=dataset_meta.root)  # opened once, read twice
        table = read_frame_table(dataset, config.reward_scheme, config.binary_success_key, config.discount)
        self._frame_table = table
        base_folder = resolve_checkpoint_folder(config.base_policy_path, config.base_policy_revision)
        preprocessor, _ = load_processors(base_folder, device=str(config.device))
        normalized = normalize_actions(preprocessor, table.actions)
        self.calql.box.set(*chunk_action_box(normalized, config.critic_chunk_length))
        self._warn_on_degenerate_box()
        logger.info(
            "Critic training data: %d frames, reward scheme %s, %d rewarded frames, mean MC return %.4f",
            table.num_frames, config.reward_scheme, int((table.rewards > 0).sum()), float(table.mc_returns.mean()),
        )
        if config.feature_cache:
            self._feature_cache = self._load_feature_cache(dataset, base_folder, preprocessor)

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

    @property
    def _uses_base_candidates(self) -> bool:
        return self.config.policy_samples == "base"

    def _load_feature_cache(self, dataset: Any, base_folder: Path, preprocessor: Any) -> CachedFeatures:
        config = self.config
        settings = {
            "feature_source": "observation" if self._observation_summary is not None else self.sampler.name,
            "feature_dim": config.critic_feature_dim,
            "candidates": config.cql_num_samples if self._uses_base_candidates else 0,
            "chunk_length": config.critic_chunk_length,
            "seed": config.seed,
        }
        root = Path(dataset.root)
        cache_dir = Path(config.feature_cache_dir) if config.feature_cache_dir else default_cache_dir(root)
        settings_hash = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
        name = f"features_{Path(config.base_policy_path).name}_{settings_hash}"  # one file per base + settings

        def build() -> tuple[Tensor, Tensor | None]:
            return self._extract_dataset_features(dataset, preprocessor)

        return load_or_build(
            cache_dir,
            name,
            cache_fingerprint(base_folder, root, settings),
            self._frame_table.num_frames,
            build,
            {"base_policy_path": config.base_policy_path, "dataset": str(root), "settings": settings},
        )

    @torch.no_grad()
    def _extract_dataset_features(self, dataset: Any, preprocessor: Any) -> tuple[Tensor, Tensor | None]:
        """Frozen features (T, F) [and base candidates (T, M, K, D)] of every frame, in frame order."""
        from torch.utils.data import DataLoader
        from tqdm import tqdm

        loader = DataLoader(dataset, batch_size=self.config.feature_cache_batch_size, shuffle=False, num_workers=0)
        generator = torch.Generator().manual_seed(self.config.seed or 0)
        features, candidates = [], []
        for batch in tqdm(loader, desc="jiti feature cache", unit="batch"):
            state_features, state_candidates = self._training_features(preprocessor(batch), generator)
            features.append(state_features.cpu())
            if state_candidates is not None:
                candidates.append(state_candidates.cpu())
        return torch.cat(features), torch.cat(candidates) if candidates else None

    @torch.no_grad()
    def critic_features(self, batch: dict[str, Any], encoding: Any = None) -> Tensor:
        """The critic's state features (B, F) of a preprocessed one-time-step batch, as training computes them
        (the frozen base's encoding of the frame, or the observation summary); `encoding` reuses one already made."""
        self._base.eval()
        if encoding is None and self._observation_summary is None:
            encoding = self.sampler.encode_frame(batch)
        return self._features(encoding, batch).float()

    @torch.no_grad()
    def _training_features(
        self, batch: dict[str, Any], generator: torch.Generator | None
    ) -> tuple[Tensor, Tensor | None]:
        """Frozen features (B, F) of a one-time-step batch, and (B, M, K, D) base candidates if configured."""
        self._base.eval()
        encoding = self.sampler.encode_frame(batch) if self._uses_base_candidates else None
        features = self.critic_features(batch, encoding)
        if not self._uses_base_candidates:
            return features, None
        noise = self.sampler.draw_noise(
            features.shape[0], self.config.cql_num_samples, features.device, generator
        )
        candidates = self.sampler.decode(encoding, noise)[:, :, : self.config.critic_chunk_length]
        return features, candidates.float()

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Cal-QL loss of the critic (and of the auxiliary actor) on a batch of chunk transitions.

        The base runs under no_grad (or not at all, with the feature cache); only the critic, the actor, its
        temperature and the optional Lagrange multiplier receive gradients.
        """
        if reduction != "mean":
            raise ValueError(
                "the jiti critic's Cal-QL loss is not per-sample: per-sample weighting (--sample_weighting) "
                "is not supported"
            )
        if self._frame_table is None:
            raise RuntimeError(
                "this jiti policy was built without a dataset, so it cannot compute the critic loss: train with "
                "`lerobot-train --policy.type=jiti --dataset.repo_id=...`, which passes the dataset metadata"
            )
        config = self.config
        k = config.critic_chunk_length
        device = batch[ACTION].device
        index = batch_frame_index(batch, self._frame_table)
        has_next = next_state_mask(batch)
        next_index = torch.where(has_next.cpu(), index + k, index)
        if self._feature_cache is not None:
            cache = self._feature_cache
            features, next_features = cache.features[index].to(device), cache.features[next_index].to(device)
            candidates = next_candidates = None
            if cache.candidates is not None:
                candidates, next_candidates = cache.candidates[index].to(device), cache.candidates[next_index].to(device)
        else:  # s_{t+K} past the episode's end is LeRobot's padding (its clamped last frame): use s_t, as cached
            features, candidates = self._training_features(split_time(batch, 0), None)
            next_features, next_candidates = self._training_features(split_time(batch, 1), None)
            next_features = without_next_state(has_next, features, next_features)
            if candidates is not None and next_candidates is not None:
                next_candidates = without_next_state(has_next, candidates, next_candidates)
        transitions = ChunkTransitions(
            features=features,
            next_features=next_features,
            actions=batch[ACTION][:, :k],
            chunk_reward=batch_rewards(batch, self._frame_table, config.reward_scheme, config.discount, k).to(device),
            has_next=has_next.to(device),
            mc_return=self._frame_table.mc_returns[index].to(device),
            base_candidates=candidates,
            next_base_candidates=next_candidates,
        )
        return self.calql.loss(self.critic, transitions)

    def update(self) -> None:
        """Soft-update the target critic (lerobot-train calls this after every optimizer step)."""
        self.calql.soft_update(self.critic, self.config.target_update_rate)

    # --- save / load -----------------------------------------------------------------------------------
    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """Config + critic weights + the base's processors + the model card (README.md, readable offline; a Hub
        push replaces it by one naming the training dataset); with `embed_base_policy`, the base too."""
        super()._save_pretrained(save_directory, state_dict=state_dict)
        build_model_card(self.config, None, None, None, None).save(save_directory / "README.md")
        base_folder = resolve_checkpoint_folder(self.config.base_policy_path, self.config.base_policy_revision)
        preprocessor, postprocessor = load_processors(base_folder, device=None)
        preprocessor.save_pretrained(save_directory)
        postprocessor.save_pretrained(save_directory)
        if self.config.embed_base_policy:
            embed_base_checkpoint(base_folder, save_directory)
            config_file = save_directory / CONFIG_NAME
            saved = json.loads(config_file.read_text())
            refer_to_embedded_base(saved)
            atomic_write_text(config_file, json.dumps(saved, indent=4))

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
        if config is None:
            config = _read_jiti_config(folder)
        weights = folder / SAFETENSORS_SINGLE_FILE
        _check_safetensors(weights)  # a clear error for missing/corrupt weights before building anything
        if (folder / EMBEDDED_BASE_DIR).is_dir():
            config.base_policy_path = str(folder / EMBEDDED_BASE_DIR)
        kwargs = {k: v for k, v in kwargs.items() if k not in ("revision", "pretrained_name_or_path")}
        return super().from_pretrained(folder, config=config, strict=True, **kwargs)

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        model._load_critic_state(Path(model_file))
        return model


def normalize_actions(preprocessor: Any, actions: Tensor) -> Tensor:
    """Raw dataset actions (T, D) in the base's normalized action space (its preprocessor's normalizer)."""
    from lerobot.processor.normalize_processor import NormalizerProcessorStep

    for step in preprocessor.steps:
        if isinstance(step, NormalizerProcessorStep):
            stats = [t for per_key in step._tensor_stats.values() for t in per_key.values()]
            device = stats[0].device if stats else actions.device
            return step._normalize_action(actions.to(device), inverse=False).cpu()
    return actions


def _without_action(batch: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in batch.items() if k != ACTION}


def _absolute_if_local(path: str | None) -> str | None:
    if path is not None and Path(path).expanduser().exists():
        return str(Path(path).expanduser().resolve())
    return path


def _read_jiti_config(folder: Path) -> JitiConfig:
    if not (folder / "config.json").is_file():
        raise FileNotFoundError(f"{folder} has no config.json: not a jiti checkpoint folder")
    try:
        config = PreTrainedConfig.from_pretrained(folder)
    except (ValueError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read the jiti config in {folder}: {err}") from err
    if not isinstance(config, JitiConfig):
        raise ValueError(f"{folder} holds a {config.type!r} policy, not a jiti checkpoint")
    return config


def _check_safetensors(path: Path) -> None:
    """Fail clearly on a missing or unreadable weights file (reads the header only)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: the checkpoint has no weights file")
    try:
        with safe_open(str(path), framework="pt"):
            pass
    except Exception as err:  # safetensors raises its own opaque error types
        raise ValueError(
            f"cannot read {path} ({type(err).__name__}: {err}); the file is corrupt or truncated: "
            "re-download or re-save the checkpoint"
        ) from err


def _read_safetensors(path: Path) -> dict[str, Tensor]:
    _check_safetensors(path)
    try:
        return load_file(str(path))
    except Exception as err:  # a valid header with truncated data fails only here
        raise ValueError(
            f"cannot read {path} ({type(err).__name__}: {err}); the file is corrupt or truncated: "
            "re-download or re-save the checkpoint"
        ) from err


def _episode_tasks(batch: dict[str, Any], batch_size: int) -> list[str]:
    """Each row's task string (lerobot-eval and lerobot-rollout pass it as `task`), "" where there is none."""
    tasks = batch.get("task")
    if isinstance(tasks, str):
        return [tasks] * batch_size
    if isinstance(tasks, (list, tuple)) and len(tasks) == batch_size:
        return [str(task) for task in tasks]
    return [""] * batch_size
