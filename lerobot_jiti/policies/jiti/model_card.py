"""The model card of a jiti critic checkpoint: README.md in every saved checkpoint, and the card pushed with it
(`--policy.push_to_hub=true`, which adds the training dataset and any evaluation found).

It states what a user needs before running the critic on a robot: which base policy it was trained for,
on which data and reward scheme, the Cal-QL settings, the JITI defaults the checkpoint runs with, and
evaluation numbers: those of `lerobot-eval` (`eval_info.json`) written into the training output folder, or a
`lerobot-jiti-report compare` result of the checkpoint against the base alone on paired episodes
(`lerobot-jiti-report card`, `write_model_card`). Built locally (no Hub validation call), so it also works offline.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from huggingface_hub import ModelCard, ModelCardData

from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig

logger = logging.getLogger(__name__)


def find_eval_results(output_dir: str | Path | None) -> dict | None:
    """The `overall` block of the newest `eval_info.json` under `output_dir`, if any."""
    if not output_dir or not Path(output_dir).is_dir():
        return None
    candidates = sorted(Path(output_dir).rglob("eval_info.json"), key=lambda p: p.stat().st_mtime)
    for path in reversed(candidates):
        try:
            return json.loads(path.read_text()).get("overall")
        except (OSError, json.JSONDecodeError):
            logger.warning("Ignoring unreadable %s for the model card", path)
    return None


def _noise_scale_note(config: JitiConfig) -> str:
    """The candidates' noise spread, where it is not the base's own (a reader of the card must know it)."""
    if config.candidate_noise_scale == 1.0:
        return ""
    return f", candidates 1..N-1 from {config.candidate_noise_scale} times the base's noise"


def _temperature_note(config: JitiConfig) -> str:
    """The softmax rule's beta (the other rules have none)."""
    return f" (beta = {config.selection_temperature})" if config.selection == "softmax" else ""


def _default_chunk_note(config: JitiConfig) -> str:
    """What runs where JITI does not intervene, when not the base's own chunk, and the dims the medoid keeps."""
    jiti = config.mode == "jiti"
    note = ", the medoid of the N where JITI does not intervene" if jiti and config.default_chunk == "medoid" else ""
    if config.uses_medoid and config.medoid_discrete_dims:
        note += f", the medoid keeping the base's own choice on action dims {config.medoid_discrete_dims}"
    if jiti and config.trigger_on_discrete_split:
        note += ", also intervening where the candidates disagree on those dims"
    return note


def _ranking_row(config: JitiConfig) -> str:
    """The card's row for the ranking loss on branching data: its files (by name, not this machine's paths) and
    weights, or none."""
    if not config.branch_data:
        return "none (Cal-QL alone)"
    names = ", ".join(f"`{path.name}`" for path in config.branch_data_paths)
    return (f"pairwise loss on branching data {names} (weight {config.branch_ranking_weight}, temperature "
            f"{config.branch_ranking_temperature}, {config.branch_ranking_batch_size} states a step)")


def build_model_card(
    config: JitiConfig, dataset_repo_id: str | None, eval_results: dict | None, license: str | None,
    tags: list[str] | None, comparison: dict | None = None,
) -> ModelCard:
    """A Markdown model card with YAML metadata for a jiti critic checkpoint; `comparison` (a `lerobot-jiti-report
    compare` result) takes the place of `eval_results` in its Evaluation section."""
    card_data = ModelCardData(
        license=license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(set(tags or []) | {"robotics", "lerobot", "jiti", "elegance-critic", "cal-ql"}),
        datasets=dataset_repo_id,
        model_name="jiti",
    )
    repo_id = config.repo_id or "<this repo>"
    # an embedded base travels in the repo's base_policy/ folder; otherwise the path or Hub id it was trained for
    base = (f"the embedded base policy (`{config.base_policy_path}/` of this repo)" if config.embed_base_policy
            else f"`{config.base_policy_path}`")
    dataset = f"`{dataset_repo_id}`" if dataset_repo_id else "not recorded in a local save (a Hub push names it)"
    if comparison:
        from lerobot_jiti.report.compare import to_markdown as comparison_markdown

        evaluation = (
            "Measured with the unchanged `lerobot-eval` on paired episodes and compared with `lerobot-jiti-report "
            "compare` (`base`: this checkpoint with `--policy.mode=off`, the base alone; `full`: "
            "`--policy.mode=full`, best of N at every decision; McNemar exact tests on the discordant pairs):\n\n"
            + comparison_markdown(comparison)
        )
    elif eval_results:
        rows = "\n".join(f"| {key} | {value} |" for key, value in eval_results.items() if not isinstance(value, list))
        evaluation = f"Results of `lerobot-eval` found in the training output folder:\n\n| metric | value |\n|---|---|\n{rows}\n"
    else:
        evaluation = (
            "Not evaluated yet. Run `lerobot-eval --policy.path=" + repo_id + " --env.type=<env> ...` and compare "
            "with `--policy.mode=off` (the base alone) and `--policy.mode=full` on the same seeds.\n"
        )
    body = f"""---
{card_data.to_yaml()}
---

# JITI Elegance Critic for {base}

An **Elegance Critic** Q(s, action chunk) trained offline with **Cal-QL** on the frozen features of the base
policy {base}, used by **Just-in-Time Intervention** (lerobot-jiti): at each new chunk the base's own chunk
is scored; when the critic's value fluctuates, {config.num_candidates} candidate chunks are sampled from the base
and the best-scored one is executed. The base policy is never retrained.

Paper: *Beyond Success: Refining Elegant Robot Manipulation from Mixed-Quality Data via Just-in-Time
Intervention* (CVPR 2026).

## Training

| setting | value |
|---|---|
| base policy | {base} (revision `{config.base_policy_revision or 'default'}`) |
| base embedded in this repo | {config.embed_base_policy} |
| dataset | {dataset} |
| reward scheme | `{config.reward_scheme}` |
| chunk length K | {config.critic_chunk_length} |
| discount gamma | {config.discount} (gamma^K across a chunk) |
| critic | {config.critic_refinement} refinement, {config.critic_ensemble_size} Q heads {list(config.critic_hidden_dims)} |
| elapsed-time input | {'steps since reset / ' + str(config.critic_time_scale) + ' (act through select_action)' if config.critic_time_scale else 'none'} |
| within-state ranking | {_ranking_row(config)} |
| Cal-QL | alpha {config.cql_alpha}{' (Lagrange, gap ' + str(config.cql_target_action_gap) + ')' if config.cql_lagrange else ' (fixed)'}, calibration {config.calql_calibration}, policy samples `{config.policy_samples}` |
| learning rates | Q {config.optimizer_lr}, refinement {config.optimizer_refinement_lr}, actor {config.optimizer_actor_lr}, temperature {config.optimizer_temperature_lr} |

## JITI defaults of this checkpoint

mode `{config.mode}`, N = {config.num_candidates}, history window k = {config.history_window},
threshold tau = {config.threshold}, selection `{config.selection}`{_temperature_note(config)}{_default_chunk_note(config)}, sampler `{config.sampler}`{_noise_scale_note(config)}.

## Evaluation

{evaluation}
## Use

```bash
pip install lerobot_policy_jiti
lerobot-eval --policy.path={repo_id} --env.type=libero_elegant --eval.n_episodes=50
lerobot-rollout --policy.path={repo_id} --robot.type=so100_follower ...
```
"""
    return ModelCard(body)


def write_model_card(checkpoint: Path, comparison: dict | None = None) -> Path:
    """Write `checkpoint/README.md` again from the checkpoint's own config (atomically), with `comparison`'s figures
    as its Evaluation section: what a saved or calibrated jiti folder needs before `hf upload`."""
    from lerobot_jiti.atomic import atomic_write_text
    from lerobot_jiti.policies.jiti.checkpoint_io import read_jiti_config  # (checkpoint_io imports this module)

    config = read_jiti_config(Path(checkpoint))
    if comparison is not None and not (isinstance(comparison, dict) and isinstance(comparison.get("variants"), dict)):
        raise ValueError("the results to put in the card are not a `lerobot-jiti-report compare` result (no "
                         "'variants'): pass the --output JSON that `lerobot-jiti-report compare` wrote")
    path = Path(checkpoint) / "README.md"
    atomic_write_text(path, build_model_card(config, None, None, None, None, comparison).content)
    return path
