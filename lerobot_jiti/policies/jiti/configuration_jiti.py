"""Configuration of the `jiti` policy: a frozen base policy, an Elegance Critic and the JITI rule.

Every field carries a comment; `lerobot-train/-eval/-rollout --help` shows them as `--policy.<field>`.
Settings that contradict each other, or that the user typed and the run would silently ignore, are refused
with a `JitiSettingsError` when the config is built, i.e. while LeRobot parses the command line, before any
env, dataset or robot exists. It is deliberately not a ValueError: draccus turns those into "Couldn't
instantiate class ..." and the user would never see what to change; `lerobot_jiti.registration` prints it as
one `error: ...` line. Which fields the user typed is read from the command line (`--policy.<field>`): a value
that only comes from a default or a saved checkpoint (e.g. N = 8 when `--policy.mode=off` is given alone) is
never refused for being unused.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, fields
from pathlib import Path

from huggingface_hub import constants as hub_constants
from huggingface_hub import get_token, try_to_load_from_cache
from lerobot.configs import PreTrainedConfig, parser
from lerobot.configs.types import NormalizationMode
from lerobot.optim import AdamWConfig

from lerobot_jiti.critic.calql import CalQLSettings, check_policy_samples
from lerobot_jiti.critic.returns import DEFAULT_DISCOUNT
from lerobot_jiti.intervention import DefaultChunk, JitiMode, SelectionRule, check_trigger_settings
from lerobot_jiti.sampling.fallback import check_perturbation_scale

SAMPLER_CHOICES = ("auto", "shared_prefix", "naive", "diffusion", "perturbation")
FEATURE_SOURCES = ("auto", "base", "observation")
REFINEMENT_HEADS = ("mlp", "vlm")
REWARD_SCHEMES = ("segment", "binary")
CRITIC_ERROR_HANDLING = ("fall_back", "raise")


class JitiSettingsError(Exception):
    """A jiti setting refused at start-up, with what to change (printed as one line by lerobot-* CLIs)."""


def typed_policy_fields(argv: list[str] | None = None) -> set[str]:
    """The `--policy.<field>` names given on this process's command line (the user's own settings), as
    LeRobot's parser finds them (`--policy.type` / `--policy.path` excluded)."""
    overrides = parser.get_cli_overrides("policy", argv) or []
    return {arg.removeprefix("--").split("=", 1)[0] for arg in overrides if arg.startswith("--")}


#: True while a saved config is read (`reading_saved_config`): the command line's `--policy.*` settings are not its own
_READING_SAVED_CONFIG: ContextVar[bool] = ContextVar("reading_saved_jiti_config", default=False)


@contextmanager
def reading_saved_config() -> Iterator[None]:
    """Build JitiConfigs from a saved checkpoint (e.g. `--policy.critic_path`'s) inside this block: the command
    line's typed settings belong to the config LeRobot builds from it, so `check_typed_settings` is not applied to
    these (a training run's --policy.branch_ranking_weight says nothing about the critic it starts from)."""
    token = _READING_SAVED_CONFIG.set(True)
    try:
        yield
    finally:
        _READING_SAVED_CONFIG.reset(token)


def _as_settings_error(rule, *values) -> None:
    """Apply a component's own settings rule (one statement of it, beside the code it protects) and report a
    breach as the refused flag, `--policy.<the rule's message>`."""
    try:
        rule(*values)
    except ValueError as err:
        raise JitiSettingsError(f"--policy.{err}") from None


def _looks_like_hub_repo_id(reference: str) -> bool:
    """`name` or `owner/name`, the form of a Hugging Face repo id (a local path has other separators)."""
    return re.fullmatch(r"[\w-][\w.-]*(/[\w-][\w.-]*)?", reference) is not None


def check_checkpoint_reference(option: str, reference: str, revision: str | None = None) -> None:
    """Refuse, before anything is built, a checkpoint reference that cannot load: a missing or non-checkpoint
    local folder, or a Hub id while the Hub is offline and nothing of it is cached."""
    path = Path(reference).expanduser()
    if path.exists():
        if not path.is_dir():
            raise JitiSettingsError(f"{option}={reference} is a file: pass the checkpoint folder holding config.json")
        if not (path / "config.json").is_file():
            raise JitiSettingsError(
                f"{option}={reference} has no config.json: pass a LeRobot checkpoint folder (the pretrained_model "
                "folder lerobot-train writes)"
            )
        return
    if not _looks_like_hub_repo_id(reference):
        raise JitiSettingsError(f"{option}={reference}: no such folder; pass an existing checkpoint folder or a Hub "
                                "repo id (owner/name)")
    if hub_constants.HF_HUB_OFFLINE and not isinstance(
        try_to_load_from_cache(reference, "config.json", revision=revision), str
    ):
        raise JitiSettingsError(
            f"{option}={reference} is not a local folder, and the Hugging Face Hub is offline (HF_HUB_OFFLINE=1) "
            "with no cached copy of it: pass a local checkpoint folder, or unset HF_HUB_OFFLINE to download it"
        )


@PreTrainedConfig.register_subclass("jiti")
@dataclass
class JitiConfig(PreTrainedConfig):
    """Wraps any LeRobot policy with critic-guided Just-in-Time Intervention.

    The base policy is loaded from `base_policy_path`, frozen and never retrained. At every new-chunk
    decision the critic scores the base's default chunk; when its value fluctuates (mode `jiti`), or at
    every decision (mode `full`), N candidate chunks are sampled and one is chosen by `selection`.
    """

    # [Base policy]
    # Local folder or Hugging Face Hub repo id of the base policy checkpoint (what you would pass to
    # `--policy.path`); resolved by LeRobot's own loader with the class registered for its type.
    base_policy_path: str | None = None
    # Hub revision (branch, tag or commit) of `base_policy_path`; ignored for local folders.
    base_policy_revision: str | None = None
    # When saving, also copy the base policy's files into `<checkpoint>/base_policy/` so the checkpoint
    # (and a Hub push of it) is self-contained. When false, the checkpoint only references the base.
    embed_base_policy: bool = False

    # [Critic weights]
    # Optional jiti checkpoint (local folder or Hub repo id) whose critic weights are loaded at start-up,
    # e.g. a critic trained with `lerobot-train --policy.type=jiti`. Its K, action dimension and feature
    # size must match this base. Without it (and without `--policy.path`) the critic is randomly
    # initialised: selection is then no better than chance, and a warning says so.
    critic_path: str | None = None

    # [Critic architecture]
    # K, the number of leading rows of each chunk the critic scores (the paper uses 10). Must not exceed
    # the base's `n_action_steps`: the critic scores only rows that will actually execute.
    critic_chunk_length: int = 10
    # State features fed to the critic: "base" = the frozen base policy's own features (VLM prefix hidden
    # states for SmolVLA, the observation encoding for diffusion; refused for bases that expose none),
    # "observation" = a fixed summary of the observation (state vectors + pooled images), "auto" = "base"
    # when the sampler exposes features, else "observation".
    critic_feature_source: str = "auto"
    # Refinement head over the state features: "mlp", or "vlm" (a small language model fed with a linear
    # projection of the features, as in the paper; set `critic_refinement_model`).
    critic_refinement: str = "mlp"
    # Local folder or Hub id of the refinement language model when `critic_refinement="vlm"`
    # (the paper: HuggingFaceTB/SmolVLM2-256M-Video-Instruct for a SmolVLA base).
    critic_refinement_model: str | None = None
    # Number of tokens the feature vector is projected into for the "vlm" refinement head.
    critic_refinement_tokens: int = 4
    # Width of the state embedding produced by the "mlp" refinement head.
    critic_state_embedding_dim: int = 256
    # Hidden layer sizes of each Q head (input: state embedding + flattened K x D chunk).
    critic_hidden_dims: tuple[int, ...] = (256, 256)
    # Number of Q heads (twin Q = 2); selection uses their minimum, a pessimistic estimate.
    critic_ensemble_size: int = 2
    # LayerNorm in the Q heads (stabilises offline Q-learning).
    critic_layer_norm: bool = True
    # Elapsed-time input: when set, the critic also reads t / critic_time_scale, t the env steps since the
    # episode began (the dataset's `frame_index` in training; steps executed since `reset()` when acting), so its
    # values can depend on the time left under an episode's step limit (Pardo et al. 2018, "Time Limits in
    # Reinforcement Learning": without it, the same state early and near the limit must get one value). Use the
    # env's step budget (LIBERO-Elegant: 520, its longest task's, T-4). None: no time input (the paper's critic).
    critic_time_scale: float | None = None
    # Size of the state features, filled in from the base at construction and checked when loading a
    # critic; leave unset.
    critic_feature_dim: int | None = None
    # Action dimension D the critic was built for, filled in from the base; leave unset.
    critic_action_dim: int | None = None
    # Rows H of every chunk jiti decides on and executes (`predict_action_chunk` returns (B, H, D)): the base's
    # own n_action_steps, filled in from the base at construction; a value given must equal the base's (jiti
    # re-decides exactly when the base would re-plan). Leave unset.
    n_action_steps: int | None = None
    # The base policy's normalization modes, mirrored at construction (with its input/output features) so
    # that LeRobot rebuilds the base's normalizer when resuming training; leave unset.
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=dict)

    # [Candidate sampling]
    # How candidates are drawn: "auto" picks the base's native sampler ("shared_prefix" for SmolVLA, pi0,
    # pi0.5 and GR00T N1.7: the VLM pass runs once, only the action expert runs N times; "diffusion": the
    # observation encoded once) and the perturbation fallback for deterministic policies when allowed.
    # "naive" replicates the observation N times (SmolVLA, pi0, pi0.5: the slow reference; for benchmarks).
    sampler: str = "auto"
    # Allow the perturbation fallback for bases with no stochastic sampler (ACT, VQ-BeT, ...): candidate 0
    # is the base chunk, the others add Gaussian noise of `perturbation_scale` (normalized action units).
    allow_fallback_sampler: bool = True
    # Standard deviation of the fallback perturbation, in normalized action units.
    perturbation_scale: float = 0.05
    # N, the number of candidate chunks sampled when intervening (candidate 0 = the base's own chunk).
    num_candidates: int = 8
    # Standard deviation of the other N-1 candidates' initial noise (diffusion / flow matching), relative to
    # the base's own (1 = the base's distribution; > 1 spreads the candidates farther from its typical chunk,
    # < 1 keeps them closer). Candidate 0, the base's own chunk, always keeps the base's noise. It applies where
    # the policy decides (lerobot-eval, lerobot-rollout, lerobot-jiti-report branch); critic training samples
    # the base's candidates at its own noise. The fallback sampler's spread is perturbation_scale instead.
    candidate_noise_scale: float = 1.0

    # [Just-in-Time Intervention]
    # "off": base policy only; "full": select among N candidates at every decision (Full-Guidance);
    # "jiti": select only when |q - mean(last k q)| > tau.
    mode: str = "jiti"
    # k, how many past decisions the moving mean of q covers.
    history_window: int = 5
    # tau, the fluctuation threshold (in critic value units) above which JITI intervenes.
    threshold: float = 0.1
    # Which candidate to execute when intervening: "best" (argmax Q), "median", "worst" (case study), "softmax" (a
    # draw with probability softmax(Q / selection_temperature): V-GPS's rule), or, ignoring Q, "random" (uniform:
    # the random-choice baseline) or "medoid" (the chunk with the least summed distance to the others over the
    # executed rows: OpenTau's best-of-N heuristic).
    selection: str = "best"
    # beta of selection "softmax", in the critic's value units: a candidate whose Q is beta higher is e times
    # likelier. V-GPS uses 1; with a critic whose candidates differ by a few hundredths that is a uniform draw, so
    # set it to a fraction of the range of Q among one state's candidates (`lerobot-jiti-report branch` reports its median).
    selection_temperature: float = 1.0
    # Which chunk a decision executes when it does not intervene (mode "jiti"): "base" (the base policy's own sample,
    # candidate 0: the paper's JITI, one chunk decoded and scored per decision) or "medoid" (the medoid of the N
    # candidates, decoded at every decision at Full-Guidance's cost: the trigger watches Q of that chunk and, when it
    # fires, `selection` chooses among the same N).
    default_chunk: str = "base"
    # Action dimensions (indices into the action vector, e.g. [6] for LIBERO's gripper) the base commands as a
    # discrete choice, read as which side of its normalization centre (0 in normalized units) a row lies on. The
    # medoid (selection "medoid" or default_chunk "medoid") is then taken among the candidates that make the base's
    # own chunk's choice on every executed row of them: a consensus of the N would otherwise keep a gripper closed
    # while only a minority of samples release it, at every decision, and never release (measured on unseen
    # objects: held at the time limit, docs/results.md). Empty: the plain medoid, OpenTau's.
    medoid_discrete_dims: list[int] = field(default_factory=list)
    # Mode "jiti" with default_chunk "medoid" only: also intervene (the critic chooses by `selection`) wherever the N
    # candidates disagree on a medoid_discrete_dims choice, i.e. some grasp or release at this decision and others
    # not, whatever the fluctuation of Q. The consensus would never take such a minority choice, the base's own draw
    # takes it at random; here the critic decides it.
    trigger_on_discrete_split: bool = False
    # What a critic exception at a decision does: "fall_back" executes the base's own chunk and warns once (a
    # robot never stops for a critic fault; the episode statistics count it), "raise" stops with the error
    # (tests, benchmarks, debugging: a broken critic never passes for the base policy).
    critic_errors: str = "fall_back"
    # Seed of the sampling noise and of random selection: every episode gets private streams seeded from
    # (seed, episode number within its task), independent of batch size, other tasks and other RNG use
    # (`sampling/noise_streams.py`). None: torch's seed when the policy is built, i.e. `lerobot-eval --seed`.
    seed: int | None = None
    # Folder where per-episode JITI statistics (decisions, interventions, q/dq traces, chosen indices)
    # are appended as JSON lines (`jiti_episodes.jsonl`) at every reset and when the policy is released (at the
    # latest at exit); typically the same folder as lerobot-eval's `--output_dir`. None keeps them in memory
    # only (`policy.episode_statistics`).
    stats_dir: str | None = None

    # [Critic training: data and rewards (lerobot-train --policy.type=jiti)]
    # Reward convention. "segment": the dataset's per-frame `next.reward` (1 inside annotated elegant
    # segments, 0 elsewhere; write it with `lerobot-jiti-annotate`). "binary": 1 on the last frame of each
    # successful episode only, 0 elsewhere (the paper's ablation). Either way an episode's last frame is
    # terminal, a chunk's reward is R_t = sum_{i<K} gamma^i r_{t+i} and its bootstrap is discounted by gamma^K.
    reward_scheme: str = "segment"
    # For reward_scheme="binary": a per-frame 0/1 column whose value on an episode's last frame marks the
    # episode successful (e.g. "next.success"). None: an episode is successful if any of its `next.reward`
    # values is positive (i.e. it holds an annotated elegant segment).
    binary_success_key: str | None = None
    # Discount per environment step; across a K-step chunk transition the discount is gamma ** K.
    discount: float = DEFAULT_DISCOUNT

    # [Critic training: frozen features]
    # Precompute the base's frozen features (and base candidates, see `policy_samples`) for every frame of
    # the dataset once, before training, and load them into memory once for training instead of
    # running the base at every step. Rebuilt automatically when the base or the dataset changes. Cached
    # features are those of the stored frames: `--dataset.image_transforms` augmentations do not reach them.
    feature_cache: bool = True
    # Folder of the feature cache; None: `~/.cache/lerobot-jiti/features/<dataset folder>-<hash of its path>/`
    # (LEROBOT_JITI_CACHE or XDG_CACHE_HOME move it), never inside or beside the dataset.
    feature_cache_dir: str | None = None
    # Frames per forward pass of the base while building the feature cache.
    feature_cache_batch_size: int = 32

    # [Critic training: Cal-QL]
    # CQL regulariser weight alpha (the paper: 5.0, fixed). With `cql_lagrange`, the scale of the learned
    # multiplier instead.
    cql_alpha: float = 5.0
    # Learn the CQL weight with a Lagrange multiplier that keeps the CQL difference near
    # `cql_target_action_gap` (Cal-QL's Lagrange form) instead of the fixed alpha.
    cql_lagrange: bool = False
    # Target of the Lagrange form (the paper: 0.5), only used with `cql_lagrange`: how far the soft maximum of Q over
    # out-of-distribution chunks may exceed Q of the data chunk, in Q's units (the CQL difference less the constant
    # its logsumexp adds, log of the sample count and the action box's log-volume; see critic/calql.py).
    cql_target_action_gap: float = 0.5
    # Samples per state for each out-of-distribution source (uniform in the action box, policy at s, policy
    # at s') and for the max-target backup over next chunks.
    cql_num_samples: int = 4
    # Temperature of the CQL logsumexp.
    cql_temperature: float = 1.0
    # Cal-QL's calibration max(Q, V_mu) on the policy samples (false: plain CQL, for ablations).
    calql_calibration: bool = True
    # Bootstrap from the max over `cql_num_samples` next chunks (Cal-QL's max-target backup) rather than
    # from a single sampled next chunk.
    max_target_backup: bool = True
    # Where the "policy" samples of the CQL term and of the backup come from: "actor" = a small auxiliary
    # tanh-Gaussian chunk actor trained alongside (log-densities known: importance-sampled logsumexp, as
    # Cal-QL and V-GPS do); "base" = candidates of the frozen base policy itself (no densities: plain
    # logsumexp with the data chunk included).
    policy_samples: str = "actor"
    # Soft target-network update rate rho, applied after every optimizer step (`policy.update()`).
    target_update_rate: float = 5e-3
    # Hidden layer sizes of the auxiliary actor.
    actor_hidden_dims: tuple[int, ...] = (256, 256)
    # Initial entropy temperature of the auxiliary actor.
    actor_initial_temperature: float = 1.0
    # Target entropy of the auxiliary actor; None: -K * D (SAC's heuristic).
    actor_target_entropy: float | None = None

    # [Critic training: within-state ranking on branching data (critic/branch_ranking.py)]
    # Results of `lerobot-jiti-report branch --output=... --env.init_states=false` over a checkpoint of THIS
    # base (its critic inputs are read from beside each JSON): at each branch state the base's N candidates and
    # how each ended in simulation. Training then adds a pairwise loss that orders Q among one state's candidates
    # by outcome (elegant > inelegant success > failure), which Cal-QL's one recorded chunk per state cannot
    # teach; results branched with --repeats R order each pair towards its chance over the R x R draws. One path, or several separated by commas (--policy.branch_data=branch_a.json,branch_b.json). Read
    # only by training; None: Cal-QL alone (the paper's recipe).
    branch_data: str | None = None
    # Weight of the ranking loss against Cal-QL's (only with `branch_data`). One gradient-norm clip covers both, so
    # the weight sets the ranking's share of each update: on the reproduction's state recipe (clip 0.5, Cal-QL's
    # gradient norm ~400) weights 1 / 10 / 30 ordered held-out branch states' candidates with AUC 0.52 / 0.61 / 0.72
    # after 1 000 updates (examples/reproduce, stage 4d).
    branch_ranking_weight: float = 30.0
    # Branch states per training step for the ranking loss, drawn with replacement (only with `branch_data`).
    branch_ranking_batch_size: int = 32
    # Temperature T of the ranking loss, in Q's units: a Q difference of T orders a pair with probability 0.73
    # (only with `branch_data`).
    branch_ranking_temperature: float = 0.1

    # [Critic training: optimizer (the training preset; the base stays frozen)]
    # Learning rate of the critic's Q heads (the paper: 1e-5).
    optimizer_lr: float = 1e-5
    # Learning rate of the critic's refinement head / feature projection (the paper: 3e-6).
    optimizer_refinement_lr: float = 3e-6
    # Learning rate of the auxiliary actor (the paper: 1e-5).
    optimizer_actor_lr: float = 1e-5
    # Learning rate of the actor's entropy temperature (the paper: 2e-5).
    optimizer_temperature_lr: float = 2e-5
    # Learning rate of the CQL Lagrange multiplier (only with `cql_lagrange`).
    optimizer_lagrange_lr: float = 3e-4
    # AdamW weight decay of the network weights (not of the temperature or the multiplier).
    optimizer_weight_decay: float = 0.0
    # Gradient-norm clip applied by lerobot-train over all trained parameters (the paper: 0.5).
    optimizer_grad_clip_norm: float = 0.5

    def __post_init__(self) -> None:
        super().__post_init__()
        # The CLI parses values as YAML 1.1, where a bare `off` is the boolean false (draccus then hands the
        # str field "False").
        if self.mode is False or self.mode == "False":
            self.mode = JitiMode.OFF.value
        self.validate_settings()
        if not _READING_SAVED_CONFIG.get():
            self.check_typed_settings(typed_policy_fields())

    @property
    def uses_medoid(self) -> bool:
        """Whether some decision of this run executes the medoid of the candidates."""
        return (self.mode != JitiMode.OFF and self.selection == SelectionRule.MEDOID) or (
            self.mode == JitiMode.JITI and self.default_chunk == DefaultChunk.MEDOID)

    def check_typed_settings(self, typed: set[str]) -> None:
        """Refuse what the user typed (`typed`: the `--policy.<field>` names on the command line) and the run
        would ignore or could not use: candidates or a selection rule with mode off, a checkpoint reference
        that cannot load, a Hub push that cannot happen. Values from defaults or a saved checkpoint pass."""
        if self.mode == JitiMode.OFF and "num_candidates" in typed and self.num_candidates > 1:
            raise JitiSettingsError(
                f"--policy.mode=off never samples candidates, so --policy.num_candidates={self.num_candidates} "
                "would be silently ignored: remove it, or use mode full/jiti"
            )
        if self.mode == JitiMode.OFF and "candidate_noise_scale" in typed and self.candidate_noise_scale != 1.0:
            raise JitiSettingsError(
                f"--policy.mode=off executes the base's own chunk only, so --policy.candidate_noise_scale="
                f"{self.candidate_noise_scale} would be silently ignored: remove it, or use mode full/jiti"
            )
        if self.mode == JitiMode.OFF and "selection" in typed and self.selection != SelectionRule.BEST:
            raise JitiSettingsError(
                f"--policy.selection={self.selection} has no effect with --policy.mode=off; remove it"
            )
        if "default_chunk" in typed and self.mode != JitiMode.JITI and self.default_chunk != DefaultChunk.BASE:
            raise JitiSettingsError(
                f"--policy.default_chunk={self.default_chunk} names what a decision executes when it does not "
                f"intervene, which never happens with --policy.mode={self.mode}, so it would be silently ignored: "
                "remove it, or use --policy.mode=jiti (for the medoid at every decision: --policy.mode=full "
                "--policy.selection=medoid)"
            )
        if "medoid_discrete_dims" in typed and self.medoid_discrete_dims and not self.uses_medoid:
            raise JitiSettingsError(
                f"--policy.medoid_discrete_dims={self.medoid_discrete_dims} only shapes the medoid, which this run "
                f"never takes (--policy.mode={self.mode}, --policy.selection={self.selection}, "
                f"--policy.default_chunk={self.default_chunk}), so it would be silently ignored: add "
                "--policy.selection=medoid (mode full or jiti) or --policy.default_chunk=medoid (mode jiti), or "
                "remove it"
            )
        if "trigger_on_discrete_split" in typed and self.trigger_on_discrete_split and self.mode != JitiMode.JITI:
            raise JitiSettingsError(
                f"--policy.trigger_on_discrete_split adds to JITI's trigger, which --policy.mode={self.mode} does not "
                "use, so it would be silently ignored: use --policy.mode=jiti or remove it"
            )
        if "selection_temperature" in typed and self.selection != SelectionRule.SOFTMAX:
            raise JitiSettingsError(
                f"--policy.selection_temperature only shapes --policy.selection=softmax, not {self.selection}, so it "
                "would be silently ignored: add --policy.selection=softmax or remove it"
            )
        if "base_policy_path" in typed and self.base_policy_path:
            check_checkpoint_reference("--policy.base_policy_path", self.base_policy_path, self.base_policy_revision)
        if "critic_path" in typed and self.critic_path:
            check_checkpoint_reference("--policy.critic_path", self.critic_path)
        ranking = sorted(typed & {"branch_ranking_weight", "branch_ranking_batch_size", "branch_ranking_temperature"})
        if ranking and not self.branch_data:
            raise JitiSettingsError(
                f"--policy.{ranking[0]} only shapes the ranking loss on --policy.branch_data, which is not set, so it "
                "would be silently ignored: add --policy.branch_data=<lerobot-jiti-report branch --output JSON> or "
                "remove it"
            )
        if self.push_to_hub and typed & {"push_to_hub", "repo_id"}:
            if hub_constants.HF_HUB_OFFLINE:
                raise JitiSettingsError(
                    "--policy.push_to_hub=true needs the Hugging Face Hub, but HF_HUB_OFFLINE=1: unset it, or pass "
                    "--policy.push_to_hub=false and push the checkpoint later"
                )
            if get_token() is None:
                raise JitiSettingsError(
                    "--policy.push_to_hub=true needs a Hugging Face token: run `hf auth login` (or set HF_TOKEN) "
                    "first, or pass --policy.push_to_hub=false"
                )

    def validate_settings(self) -> None:
        """Refuse contradictory settings with a message that says what to change."""
        if self.branch_ranking_weight <= 0 or self.branch_ranking_temperature <= 0 or self.branch_ranking_batch_size < 1:
            raise JitiSettingsError(
                "--policy.branch_ranking_weight and --policy.branch_ranking_temperature must be > 0 and "
                "--policy.branch_ranking_batch_size >= 1, got "
                f"{self.branch_ranking_weight}, {self.branch_ranking_temperature}, {self.branch_ranking_batch_size}"
            )
        if self.mode not in JitiMode._value2member_map_:
            raise JitiSettingsError(f"--policy.mode={self.mode!r} is not one of {[m.value for m in JitiMode]}")
        if self.selection not in SelectionRule._value2member_map_:
            raise JitiSettingsError(
                f"--policy.selection={self.selection!r} is not one of {[s.value for s in SelectionRule]}"
            )
        if self.default_chunk not in DefaultChunk._value2member_map_:
            raise JitiSettingsError(
                f"--policy.default_chunk={self.default_chunk!r} is not one of {[d.value for d in DefaultChunk]}"
            )
        if not (math.isfinite(self.selection_temperature) and self.selection_temperature > 0):
            raise JitiSettingsError(
                f"--policy.selection_temperature must be a finite number > 0, got {self.selection_temperature}"
            )
        if len(set(self.medoid_discrete_dims)) != len(self.medoid_discrete_dims) or not all(
                isinstance(dim, int) and not isinstance(dim, bool) for dim in self.medoid_discrete_dims):
            raise JitiSettingsError(
                f"--policy.medoid_discrete_dims must be distinct action indices, e.g. [6], got {self.medoid_discrete_dims}"
            )
        if self.trigger_on_discrete_split and self.mode == JitiMode.JITI and (
                self.default_chunk != DefaultChunk.MEDOID or not self.medoid_discrete_dims):
            raise JitiSettingsError(
                "--policy.trigger_on_discrete_split needs --policy.default_chunk=medoid (so that every decision "
                "decodes the N candidates) and --policy.medoid_discrete_dims naming the discrete action dims (e.g. "
                f"[6]), got default_chunk={self.default_chunk}, medoid_discrete_dims={self.medoid_discrete_dims}"
            )
        if self.critic_errors not in CRITIC_ERROR_HANDLING:
            raise JitiSettingsError(
                f"--policy.critic_errors={self.critic_errors!r} is not one of {list(CRITIC_ERROR_HANDLING)}"
            )
        if self.sampler not in SAMPLER_CHOICES:
            raise JitiSettingsError(f"--policy.sampler={self.sampler!r} is not one of {list(SAMPLER_CHOICES)}")
        if self.critic_feature_source not in FEATURE_SOURCES:
            raise JitiSettingsError(
                f"--policy.critic_feature_source={self.critic_feature_source!r} is not one of "
                f"{list(FEATURE_SOURCES)}"
            )
        if self.critic_refinement not in REFINEMENT_HEADS:
            raise JitiSettingsError(
                f"--policy.critic_refinement={self.critic_refinement!r} is not one of {list(REFINEMENT_HEADS)}"
            )
        if self.critic_refinement == "vlm" and not self.critic_refinement_model:
            raise JitiSettingsError(
                "--policy.critic_refinement=vlm needs --policy.critic_refinement_model=<local folder or Hub id> "
                "(e.g. HuggingFaceTB/SmolVLM2-256M-Video-Instruct)"
            )
        if self.critic_refinement != "vlm" and self.critic_refinement_model:
            raise JitiSettingsError(
                "--policy.critic_refinement_model is only used with --policy.critic_refinement=vlm; "
                "set both or neither"
            )
        if self.num_candidates < 1:
            raise JitiSettingsError(f"--policy.num_candidates must be >= 1, got {self.num_candidates}")
        if self.mode != JitiMode.OFF and self.num_candidates < 2:
            raise JitiSettingsError(
                f"--policy.mode={self.mode} selects among candidates and needs --policy.num_candidates >= 2 "
                "(or use --policy.mode=off to run the base policy alone)"
            )
        if not (math.isfinite(self.candidate_noise_scale) and self.candidate_noise_scale > 0):
            raise JitiSettingsError(
                f"--policy.candidate_noise_scale must be a positive, finite multiple of the base's noise (1 = the "
                f"base's own distribution), got {self.candidate_noise_scale}"
            )
        if self.critic_chunk_length < 1:
            raise JitiSettingsError(f"--policy.critic_chunk_length (K) must be >= 1, got {self.critic_chunk_length}")
        _as_settings_error(check_trigger_settings, self.history_window, self.threshold)
        if self.critic_ensemble_size < 1:
            raise JitiSettingsError(f"--policy.critic_ensemble_size must be >= 1, got {self.critic_ensemble_size}")
        if self.critic_time_scale is not None and not self.critic_time_scale > 0:
            raise JitiSettingsError(
                f"--policy.critic_time_scale must be a positive number of env steps (e.g. the episode's step budget), "
                f"got {self.critic_time_scale}; leave it unset for a critic without the elapsed-time input"
            )
        if not self.critic_hidden_dims or any(d < 1 for d in self.critic_hidden_dims):
            raise JitiSettingsError(f"--policy.critic_hidden_dims must be positive sizes, got {self.critic_hidden_dims}")
        _as_settings_error(check_perturbation_scale, self.perturbation_scale)
        if self.sampler == "perturbation" and not self.allow_fallback_sampler:
            raise JitiSettingsError(
                "--policy.sampler=perturbation contradicts --policy.allow_fallback_sampler=false"
            )
        if not 0.0 < self.discount <= 1.0:
            raise JitiSettingsError(f"--policy.discount must be in (0, 1], got {self.discount}")
        self._validate_training_settings()

    def _validate_training_settings(self) -> None:
        if self.reward_scheme not in REWARD_SCHEMES:
            raise JitiSettingsError(f"--policy.reward_scheme={self.reward_scheme!r} is not one of {list(REWARD_SCHEMES)}")
        if self.binary_success_key and self.reward_scheme != "binary":
            raise JitiSettingsError(
                "--policy.binary_success_key is only used with --policy.reward_scheme=binary; set both or neither"
            )
        _as_settings_error(check_policy_samples, self.policy_samples)
        if self.cql_alpha < 0:
            raise JitiSettingsError(f"--policy.cql_alpha must be >= 0, got {self.cql_alpha}")
        if self.cql_num_samples < 1:
            raise JitiSettingsError(f"--policy.cql_num_samples must be >= 1, got {self.cql_num_samples}")
        if self.cql_temperature <= 0:
            raise JitiSettingsError(f"--policy.cql_temperature must be > 0, got {self.cql_temperature}")
        if not 0.0 < self.target_update_rate <= 1.0:
            raise JitiSettingsError(f"--policy.target_update_rate must be in (0, 1], got {self.target_update_rate}")
        if self.feature_cache_batch_size < 1:
            raise JitiSettingsError(f"--policy.feature_cache_batch_size must be >= 1, got {self.feature_cache_batch_size}")
        if self.policy_samples == "base":
            self._refuse_changed(
                "--policy.policy_samples=base trains no actor",
                ("actor_hidden_dims", "actor_initial_temperature", "actor_target_entropy",
                 "optimizer_actor_lr", "optimizer_temperature_lr"),
                "use --policy.policy_samples=actor",
            )
        if not self.cql_lagrange:
            self._refuse_changed(
                "without --policy.cql_lagrange=true the CQL weight is fixed",
                ("cql_target_action_gap", "optimizer_lagrange_lr"),
                "set --policy.cql_lagrange=true",
            )

    def _refuse_changed(self, reason: str, names: tuple[str, ...], alternative: str) -> None:
        """Refuse fields moved from their defaults when `reason` makes them ineffective."""
        defaults = {f.name: f.default for f in fields(self)}
        changed = [
            name for name in names
            if (tuple(v) if isinstance(v := getattr(self, name), list) else v) != defaults[name]
        ]
        if changed:
            raise JitiSettingsError(
                f"{reason}, so {', '.join('--policy.' + name for name in changed)} would be silently ignored: "
                f"remove {'it' if len(changed) == 1 else 'them'} or {alternative}"
            )

    @property
    def branch_data_paths(self) -> list[Path]:
        """The branching results `branch_data` lists (comma-separated), as paths; [] without it."""
        return [Path(part.strip()) for part in (self.branch_data or "").split(",") if part.strip()]

    def calql_settings(self) -> CalQLSettings:
        """The loss hyper-parameters of `lerobot_jiti.critic.calql`: the fields above of the same names."""
        return CalQLSettings(**{setting.name: getattr(self, setting.name) for setting in fields(CalQLSettings)})

    # [LeRobot PreTrainedConfig interface]
    @property
    def observation_delta_indices(self) -> list[int]:
        """s_t and s_{t+K}: the two ends of a chunk transition for critic training."""
        return [0, self.critic_chunk_length]

    @property
    def action_delta_indices(self) -> list[int]:
        """The K actions of the chunk A_t = a[t .. t+K-1]."""
        return list(range(self.critic_chunk_length))

    @property
    def reward_delta_indices(self) -> list[int]:
        """The K rewards r[t .. t+K-1] summed (discounted) into the chunk reward R_t."""
        return list(range(self.critic_chunk_length))

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        """Check the settings and the base reference (features themselves come from the base policy)."""
        self.validate_settings()
        if not self.base_policy_path:
            raise ValueError(
                "--policy.base_policy_path is required: the local folder or Hub repo id of the LeRobot policy "
                "to wrap (e.g. lerobot/smolvla_libero or outputs/train/my_policy/checkpoints/last/pretrained_model)"
            )
