"""`lerobot-jiti-calibrate`: choose JITI's threshold tau (and window k) from observed critic fluctuations.

Procedure (on TRAINING tasks or training-time rollouts, never on the evaluation episodes):

1. Run the jiti checkpoint with interventions disabled but the critic still watching, and keep its per-decision
   log: `lerobot-eval ... --policy.mode=jiti --policy.threshold=inf --policy.stats_dir=DIR` (or the same
   `--policy.*` flags with `lerobot-rollout` on the arm). Every decision's q (critic value of the base's
   default chunk) lands in `DIR/jiti_episodes.jsonl`.
2. `lerobot-jiti-calibrate DIR --target_rate 0.3 --history_windows 3,5,8` replays those q sequences through the
   same `InterventionController` the policy uses, for each window k, and returns the tau at which the given
   fraction of decisions would intervene, with the dq distribution it came from.
3. Optionally `--checkpoint CKPT --window K --save NEW` writes a copy of the jiti checkpoint that runs JITI with
   that k and its tau (`lerobot-eval --policy.path=NEW` / `lerobot-rollout --policy.path=NEW` need no flags);
   `--embed_base` also copies the base policy into it, so the folder is self-contained (ship it to the robot
   or push it to the Hub as is).

The q sequences come from the base policy acting alone; once JITI intervenes the trajectory (and so later q)
changes, so the realized rate can differ from the target: check it in the evaluation's own statistics.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.report.cli import JITI_EPISODES
PERCENTILES = (50, 75, 90, 95, 99)


class CalibrationError(ValueError):
    """The statistics cannot calibrate a threshold; the message says how to produce usable ones."""


def read_q_sequences(paths: list[Path]) -> list[list[float]]:
    """The per-episode q sequences of jiti statistics files (or folders holding `jiti_episodes.jsonl`)."""
    sequences = []
    for path in paths:
        path = Path(path)
        file = path / JITI_EPISODES if path.is_dir() else path
        if not file.is_file():
            raise CalibrationError(f"{file} does not exist: pass jiti statistics files or the --policy.stats_dir "
                                   "folders that hold them")
        for number, line in enumerate(file.read_text().splitlines(), start=1):
            if not line.strip():
                continue
            try:
                q = json.loads(line)["q"]
            except (json.JSONDecodeError, KeyError, TypeError) as err:
                raise CalibrationError(f"{file}:{number} is not a jiti episode record ({err})") from err
            sequences.append([float(v) for v in q])
    scored = [q for q in sequences if any(math.isfinite(v) for v in q)]
    if not scored:
        raise CalibrationError(
            "no decision in these statistics was scored by the critic (they come from --policy.mode=off or full): "
            "rerun with --policy.mode=jiti --policy.threshold=inf --policy.stats_dir=<dir>"
        )
    return scored


def replay_fluctuations(q_sequences: list[list[float]], history_window: int) -> np.ndarray:
    """dq of every scored decision, computed by the policy's own `InterventionController` with window k."""
    import torch  # here, not at the top: `--help` does not wait for torch

    from lerobot_jiti.intervention import InterventionController, JitiMode

    controller = InterventionController(JitiMode.JITI, history_window, threshold=math.inf)
    fluctuations = []
    for sequence in q_sequences:
        controller.reset()
        for q in sequence:
            _, dq = controller.decide(torch.tensor([q]), batch_size=1)
            if math.isfinite(float(dq[0])):
                fluctuations.append(float(dq[0]))
    return np.asarray(fluctuations, dtype=np.float64)


def threshold_for_rate(fluctuations: np.ndarray, target_rate: float) -> float:
    """A tau with at most `target_rate` of the decisions having dq > tau.

    tau lies halfway between the last dq allowed to stay below and the first allowed to exceed, so a rerun
    whose q differ in the last bits (other thread counts, another machine) makes the same decisions.
    """
    if not 0.0 < target_rate < 1.0:
        raise CalibrationError(f"--target_rate must be in (0, 1), got {target_rate}")
    values = np.sort(fluctuations)
    allowed = math.floor(target_rate * len(values))  # decisions that may exceed tau
    if allowed == 0:
        return float(values[-1])
    return float((values[len(values) - allowed - 1] + values[len(values) - allowed]) / 2)


def calibrate(q_sequences: list[list[float]], target_rate: float, history_windows: list[int]) -> dict:
    """tau per window k for the target intervention rate, and the dq distribution behind it."""
    results = []
    for window in history_windows:
        dq = replay_fluctuations(q_sequences, window)
        tau = threshold_for_rate(dq, target_rate)
        results.append({
            "history_window": window,
            "threshold": tau,
            "rate_on_calibration_data": round(float((dq > tau).mean()), 4),
            "decisions": int(len(dq)),
            "dq_percentiles": {str(p): round(float(np.percentile(dq, p)), 6) for p in PERCENTILES},
            "flags": f"--policy.history_window={window} --policy.threshold={tau!r}",
        })
    return {"episodes": len(q_sequences), "target_rate": target_rate, "windows": results}


def write_calibrated_checkpoint(checkpoint: Path, window: dict, output: Path, embed_base: bool = False) -> Path:
    """A copy of a jiti checkpoint whose config runs JITI with the calibrated k and tau (never in place);
    with `embed_base`, the base policy it wraps is copied in as well (`base_policy/`). Its model card (README.md)
    is written again from the new config, so it states the tau, k and base the copy runs with."""
    from lerobot_jiti.policies.jiti.base_loading import (
        EMBEDDED_BASE_DIR,
        embed_base_checkpoint,
        refer_to_embedded_base,
        resolve_checkpoint_folder,
    )
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiConfig
    from lerobot_jiti.policies.jiti.model_card import write_model_card

    config_file = checkpoint / "config.json"
    if not config_file.is_file():
        raise CalibrationError(f"--checkpoint {checkpoint} has no config.json: pass a saved jiti checkpoint folder "
                               "(e.g. outputs/train/<run>/checkpoints/last/pretrained_model)")
    config = json.loads(config_file.read_text())
    if config.get("type") != "jiti":
        raise CalibrationError(f"--checkpoint {checkpoint} is a {config.get('type')!r} policy, not a jiti checkpoint")
    if output.exists():
        raise CalibrationError(f"--save {output} already exists; pick a new folder (a checkpoint is never "
                               "overwritten)")
    config.update(mode="jiti", history_window=window["history_window"], threshold=window["threshold"])
    if config.get("num_candidates", 1) < 2:  # trained with 1 (JITI needs >= 2): the config's own default
        config["num_candidates"] = JitiConfig.num_candidates
    partial = output.with_name(output.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    shutil.copytree(checkpoint, partial)
    try:
        if embed_base and not (partial / EMBEDDED_BASE_DIR).is_dir():
            base = resolve_checkpoint_folder(config["base_policy_path"], config.get("base_policy_revision"),
                                             what="base policy")
            embed_base_checkpoint(base, partial)
        if embed_base:  # loading prefers the embedded copy
            refer_to_embedded_base(config)
        (partial / "config.json").write_text(json.dumps(config, indent=4) + "\n")
        # reads the edited config back, so it must still validate; the copied card named the old tau
        write_model_card(partial)
    except Exception:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    os.replace(partial, output)
    return output


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-calibrate",
        description="Choose JITI's threshold tau for a target intervention rate from critic statistics recorded "
        "on training tasks with interventions off (--policy.mode=jiti --policy.threshold=inf "
        "--policy.stats_dir=DIR). Prints one JSON object with tau per history window k.",
    )
    parser.add_argument("stats", nargs="+", type=Path,
                        help="jiti_episodes.jsonl files, or the --policy.stats_dir folders holding them")
    parser.add_argument("--target_rate", type=float, default=0.3,
                        help="fraction of decisions that should intervene (default 0.3: under the paper's 40%% "
                        "of Full-Guidance's interventions)")
    parser.add_argument("--history_windows", default="5",
                        help="comma-separated windows k to calibrate (the policy's --policy.history_window; "
                        "default 5, its default)")
    parser.add_argument("--output", type=Path, default=None, help="also write the JSON to this file")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="a jiti checkpoint folder to copy with the calibrated settings (needs --save)")
    parser.add_argument("--window", type=int, default=None,
                        help="which calibrated k goes into the copy (default: the first of --history_windows)")
    parser.add_argument("--save", type=Path, default=None,
                        help="new folder for the calibrated copy of --checkpoint (mode jiti, its k and tau)")
    parser.add_switch("--embed_base",
                        help="with --save: copy the base policy into the new folder too (self-contained)")
    args = parser.parse_args(argv)
    if (args.checkpoint is None) != (args.save is None):
        parser.error("--checkpoint and --save go together: the copy of CHECKPOINT is written to SAVE")
    if args.embed_base and args.save is None:
        parser.error("--embed_base applies to the copy written by --checkpoint ... --save ...; add them")
    try:
        windows = [int(k) for k in args.history_windows.split(",") if k.strip()]
        if not windows or min(windows) < 1:
            raise CalibrationError("--history_windows must list integers >= 1, e.g. 3,5,8")
        window = windows[0] if args.window is None else args.window
        if window not in windows:
            raise CalibrationError(f"--window {window} is not among --history_windows {args.history_windows}")
        result = calibrate(read_q_sequences(args.stats), args.target_rate, windows)
        if args.checkpoint is not None:
            chosen = next(w for w in result["windows"] if w["history_window"] == window)
            result["checkpoint"] = str(write_calibrated_checkpoint(args.checkpoint, chosen, args.save, args.embed_base))
    except (ValueError, FileNotFoundError) as err:  # CalibrationError, int() on a bad --history_windows entry,
        parser.error(str(err))  # and a base policy that --embed_base cannot find
    text = json.dumps(result, indent=2)
    if args.output is not None:
        from lerobot_jiti.atomic import atomic_write_text

        atomic_write_text(args.output, text + "\n")
    print(text)


if __name__ == "__main__":
    main()
