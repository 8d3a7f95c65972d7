"""`lerobot-jiti-report <lerobot-eval output dir>`: per-task SR / ESR / violation table, and q-trace plots.

`lerobot-jiti-report compare --variant NAME=DIR ... --pair A:B ...` puts several runs on the same episodes
side by side with confidence intervals and McNemar tests (`report/compare.py`); `lerobot-jiti-report curve
--checkpoint STEP=DIR ...` draws a learning curve from the evaluations of several checkpoints (`report/curve.py`);
`lerobot-jiti-report fit --checkpoint NAME=DIR ... --dataset.root DATASET` measures how closely checkpoints' sampled
chunks match the recorded ones, per task, without simulating (`report/fit.py`); `lerobot-jiti-report rank
--policy.path JITI --dataset.root DATASET` checks that a critic ranks elegant chunks above violating ones across
episodes (`critic/ranking.py`); `lerobot-jiti-report branch --policy.path JITI` checks, by executing every candidate
of one state in its own copy of the simulation, that it picks those that end elegant (`critic/branching.py`);
`lerobot-jiti-report card --policy.path JITI --results COMPARE.json` writes a checkpoint's model card with those
figures (`policies/jiti/model_card.py`).

Reads what the unchanged `lerobot-eval` wrote (`eval_info.json`: per-episode successes per task) plus the
per-episode records this plugin adds next to it: `libero_elegant_episodes.jsonl` (written by the env wrapper
at each episode end: task, task/elegant success, criteria flags, violations) and, for the `jiti` policy,
`jiti_episodes.jsonl` (decisions, interventions, q/dq traces). Writes `report.md`, `report.json` and, with
`--plot_episodes`, `q_trace_<n>.png` (q per decision, interventions marked).
"""

from __future__ import annotations

import json
import logging
import sys
from collections import defaultdict
from pathlib import Path

from lerobot_jiti.atomic import write_result
from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.envs.libero_elegant.constraints import CRITERIA
from lerobot_jiti.envs.libero_elegant.outcome import FAILURE_MODES

ENV_EPISODES = "libero_elegant_episodes.jsonl"  # the env's EPISODES_FILE (not imported: that loads LIBERO)
JITI_EPISODES = "jiti_episodes.jsonl"
STILL_AT_END_STEPS = 40  # a failure whose hand was still this many final steps (2 s) is counted as frozen


def read_jsonl(path: Path) -> list[dict]:
    """The records of a JSON-lines log (lerobot-eval's per-episode files); [] for a file that does not exist."""
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def build_report(eval_dir: Path) -> dict:
    """Per-task and overall figures from one lerobot-eval output folder, whatever the env.

    With the libero_elegant env's per-episode records: SR, ESR, violation rates and failure modes per task.
    With any other env: the task success LeRobot recorded in `eval_info.json` per task. With a jiti policy:
    its intervention summary (`jiti`) from `jiti_episodes.jsonl`.
    """
    episodes = read_jsonl(eval_dir / ENV_EPISODES)
    jiti = read_jsonl(eval_dir / JITI_EPISODES)
    eval_info_path = eval_dir / "eval_info.json"
    eval_info = json.loads(eval_info_path.read_text()) if eval_info_path.is_file() else None
    if episodes:
        by_task: dict[str, list[dict]] = defaultdict(list)
        for episode in episodes:
            by_task[episode["task"]].append(episode)
        report = {"env": "libero_elegant", "tasks": {name: _figures(rows) for name, rows in sorted(by_task.items())},
                  "overall": _figures(episodes)}
    elif eval_info is not None:
        report = {"env": "any", **_success_figures(eval_info)}
    else:
        raise FileNotFoundError(
            f"{eval_dir} holds no lerobot-eval results (no eval_info.json, no {ENV_EPISODES}): pass the "
            "--output_dir of a finished lerobot-eval run; for libero_elegant's per-constraint figures run "
            "lerobot-eval with --env.stats_dir set to that same folder"
        )
    if jiti:
        from lerobot_jiti.policies.jiti.episode_log import summarize

        report["jiti"] = summarize(jiti)
        report["overall"]["interventions_per_episode"] = report["jiti"]["interventions_per_episode"]
        report["overall"]["decisions_per_episode"] = report["jiti"]["decisions"] / len(jiti)
    if eval_info is not None:
        report["lerobot_eval_pc_success"] = eval_info["overall"]["pc_success"]
    return report


def _success_figures(eval_info: dict) -> dict:
    """Per-task and overall success from lerobot-eval's eval_info.json (any env: no elegance monitors)."""
    tasks = {}
    for entry in eval_info.get("per_task", []):
        successes = entry["metrics"]["successes"]
        name = f"{entry['task_group']}/{entry['task_id']}"
        tasks[name] = {"episodes": len(successes),
                       "sr": 100.0 * sum(bool(s) for s in successes) / len(successes) if successes else 0.0}
    overall = eval_info["overall"]
    return {"tasks": tasks, "overall": {"episodes": overall["n_episodes"], "sr": overall["pc_success"]}}


def _figures(rows: list[dict]) -> dict:
    n = len(rows)
    figures = {
        "episodes": n,
        "sr": 100.0 * sum(r["task_success"] for r in rows) / n,
        "esr": 100.0 * sum(r["elegant_success"] for r in rows) / n,
    }
    for criterion in CRITERIA:
        figures[f"violation_rate_{criterion}"] = 100.0 * sum(not r[f"itc_{criterion}"] for r in rows) / n
    figures["task_failures"] = _failure_modes(rows)
    return figures


def _failure_modes(rows: list[dict]) -> dict:
    """Counts of the task failures' modes (`outcome.py`) and of those frozen at the end; records written before
    the env recorded outcomes have none and are counted as `unrecorded`."""
    failures = [r for r in rows if not r["task_success"]]
    outcomes = [r["outcome"] for r in failures if "outcome" in r]
    counts = {mode: sum(o["failure_mode"] == mode for o in outcomes) for mode in FAILURE_MODES}
    counts["still_at_end"] = sum(o["still_steps_at_end"] >= STILL_AT_END_STEPS for o in outcomes)
    counts["unrecorded"] = len(failures) - len(outcomes)
    return {"count": len(failures), **counts}


def to_markdown(report: dict) -> str:
    if report.get("env") == "any":
        lines = ["| task | episodes | SR % |", "|---|---|---|"]
        for name, figures in [*report["tasks"].items(), ("overall", report["overall"])]:
            lines.append(f"| {name} | {figures['episodes']} | {figures['sr']:.1f} |")
        lines.append("\n(Success as lerobot-eval recorded it; ESR and violations need --env.type=libero_elegant.)")
    else:
        lines = _elegance_markdown(report)
    if "jiti" in report:
        jiti = report["jiti"]
        latency = "-" if jiti["decision_ms_median"] is None else f"{jiti['decision_ms_median']:.1f}"
        lines.append(
            f"\nJITI: {jiti['interventions_per_episode']:.2f} interventions per episode "
            f"({report['overall']['decisions_per_episode']:.1f} decisions, intervention rate "
            f"{100 * jiti['intervention_rate']:.1f} %), decision latency {latency} ms median"
            + (f", {jiti['critic_failures']} critic failures." if jiti["critic_failures"] else ".")
        )
    return "\n".join(lines) + "\n"


def _elegance_markdown(report: dict) -> list[str]:
    """The libero_elegant tables: SR / ESR / violation rates, and the task failures by mode."""
    columns = ["episodes", "sr", "esr", *(f"violation_rate_{c}" for c in CRITERIA)]
    header = "| task | episodes | SR % | ESR % | " + " | ".join(f"{c} viol. %" for c in CRITERIA) + " |"
    lines = [header, "|" + "---|" * (len(columns) + 1)]
    rows = [*report["tasks"].items(), ("overall", report["overall"])]
    for name, figures in rows:
        cells = [f"{figures[c]:.0f}" if c == "episodes" else f"{figures[c]:.1f}" for c in columns]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    failure_columns = [*FAILURE_MODES, "still_at_end"]
    caption = (f"Task failures (all time-outs) by what happened to the object; `still_at_end`: the hand still for "
               f"the last {STILL_AT_END_STEPS}+ steps (any mode).")
    lines += ["", caption, "", "| task | failures | " + " | ".join(failure_columns) + " |",
              "|" + "---|" * (len(failure_columns) + 2)]
    for name, figures in rows:
        failures = figures["task_failures"]
        unrecorded = f" ({failures['unrecorded']} unrecorded)" if failures["unrecorded"] else ""
        lines.append(f"| {name} | {failures['count']}{unrecorded} | "
                     + " | ".join(str(failures[c]) for c in failure_columns) + " |")
    return lines


def plot_q_traces(eval_dir: Path, indices: list[int]) -> list[Path]:
    """One PNG per chosen jiti episode: q at every decision, interventions marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = read_jsonl(eval_dir / JITI_EPISODES)
    written = []
    for index in indices:
        if index >= len(episodes):
            raise ValueError(f"--plot_episodes {index}: only {len(episodes)} jiti episodes in {eval_dir}")
        episode = episodes[index]
        steps, q = episode["steps"], episode["q"]
        fig, ax = plt.subplots(figsize=(7, 3))
        ax.plot(steps, q, marker=".", label="q of the base chunk")
        marked = [(s, v) for s, v, hit in zip(steps, q, episode["intervened"], strict=True) if hit]
        if marked:
            ax.scatter(*zip(*marked, strict=True), color="red", zorder=3, label="intervention")
        ax.set_xlabel("environment step")
        ax.set_ylabel("critic value")
        ax.set_title(f"episode {index}: {episode['interventions']} interventions")
        ax.legend(loc="best")
        fig.tight_layout()
        path = eval_dir / f"q_trace_{index}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def _emit(output: Path | None, result: dict, markdown: str) -> None:
    """Print a sub-command's Markdown table; with --output, write the JSON and the table there first."""
    if output is not None:
        write_result(output, result, markdown)
    print(markdown, end="")


def _named_paths(items: list[str], error: str) -> dict[str, Path]:
    """NAME=PATH option values as {name: path}; ValueError(`error`) if one lacks the `=`."""
    if any("=" not in item for item in items):
        raise ValueError(error)
    return {name: Path(path) for name, path in (item.split("=", 1) for item in items)}


def compare_main(argv: list[str]) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-report compare",
        description="Compare lerobot-eval runs of several variants on the same (paired) episodes: SR / ESR with "
        "95 % Wilson intervals, interventions per episode, McNemar exact tests between chosen pairs.",
    )
    parser.add_argument("--variant", action="append", required=True, metavar="NAME=DIR",
                        help="a variant's name and its lerobot-eval output folder (repeat for each variant)")
    parser.add_argument("--pair", action="append", default=[], metavar="FIRST:SECOND",
                        help="two variant names to test against each other (repeatable), e.g. jiti:base")
    parser.add_argument("--output", type=Path, default=None,
                        help="write the JSON here (and the Markdown table beside it, .md)")
    args = parser.parse_args(argv)
    from lerobot_jiti.report.compare import compare_runs
    from lerobot_jiti.report.compare import to_markdown as compare_markdown

    try:
        variants = _named_paths(args.variant, "--variant must be NAME=DIR, e.g. --variant jiti=outputs/eval/jiti")
        if any(":" not in item for item in args.pair):
            raise ValueError("--pair must be FIRST:SECOND, e.g. --pair jiti:base")
        pairs = [tuple(item.split(":", 1)) for item in args.pair]
        result = compare_runs(variants, pairs)
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    _emit(args.output, result, compare_markdown(result))


def curve_main(argv: list[str]) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-report curve",
        description="A policy's learning curve: SR / ESR (95 % Wilson intervals) overall and per task for each "
        "evaluated checkpoint, optionally beside the demonstrator it imitates; writes JSON, Markdown and a plot.",
    )
    parser.add_argument("--checkpoint", action="append", required=True, metavar="STEP=DIR",
                        help="a checkpoint's training step and the lerobot-eval output folder of its evaluation "
                        "(repeat for each checkpoint)")
    parser.add_argument("--demonstrator", action="append", default=[], type=Path, metavar="DATASET_ROOT",
                        help="a dataset written by lerobot-jiti-collect: its demonstrations' SR / ESR on the "
                        "evaluated tasks go beside the curve (repeatable)")
    parser.add_argument("--output", type=Path, required=True,
                        help="the JSON file to write; the Markdown table (.md) and the plot (.png) go beside it")
    args = parser.parse_args(argv)
    from lerobot_jiti.report.curve import learning_curve, plot_curve  # matplotlib: after --help
    from lerobot_jiti.report.curve import to_markdown as curve_markdown

    try:
        checkpoints = {}
        for item in args.checkpoint:
            step, sep, folder = item.partition("=")
            if not sep or not step.isdigit():
                raise ValueError(f"--checkpoint must be STEP=DIR with an integer step, e.g. "
                                 f"--checkpoint 5000=outputs/curve/005000; got {item!r}")
            checkpoints[int(step)] = Path(folder)
        result = learning_curve(checkpoints, args.demonstrator)
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    markdown = curve_markdown(result)
    write_result(args.output, result, markdown)
    plot_curve(result, args.output.with_suffix(".png"))
    print(markdown, end="")
    print(f"plot: {args.output.with_suffix('.png')}")


def fit_main(argv: list[str]) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-report fit",
        renamed={"--root": "--dataset.root"},
        description="How closely policy checkpoints' sampled action chunks match a dataset's recorded ones, per "
        "task, in the dataset's action units (no simulation: seconds, where a learning-curve point "
        "takes minutes); beside the error of always predicting the mean action. Writes JSON and Markdown.",
    )
    parser.add_argument("--checkpoint", action="append", required=True, metavar="NAME=DIR",
                        help="a name and a LeRobot policy checkpoint (its pretrained_model folder); repeat to "
                        "compare several on the same frames")
    parser.add_argument("--dataset.root", dest="root", type=Path, required=True,
                        help="a LeRobotDataset root, e.g. the data the policy was trained on or held-out episodes")
    parser.add_argument("--frames", type=int, default=512,
                        help="recorded frames drawn (seeded, the same for every checkpoint)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the frame draw and of the sampling noise")
    parser.add_argument("--output", type=Path, default=None,
                        help="write the JSON here (and the Markdown table beside it, .md)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    try:
        if args.frames < 1:
            raise ValueError(f"--frames must be at least 1, got {args.frames}")
        checkpoints = _named_paths(args.checkpoint, "--checkpoint must be NAME=DIR, e.g. --checkpoint "
                                   "15k=outputs/train/checkpoints/015000/pretrained_model")
        from lerobot_jiti.report.fit import chunk_fit
        from lerobot_jiti.report.fit import to_markdown as fit_markdown

        result = chunk_fit(checkpoints, args.root, frames=args.frames, seed=args.seed)
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    _emit(args.output, result, fit_markdown(result))


def rank_main(argv: list[str]) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-report rank",
        renamed={"--root": "--dataset.root", "--policy": "--policy.path"},
        description="Does a jiti checkpoint's Elegance Critic rank chunks that continue elegantly above chunks "
        "that lead into a violation? Scores the recorded chunks in a window before each episode's release "
        "(elegant episodes) or first violation (violation episodes) of a lerobot-jiti-collect dataset and reports "
        "the AUC per task, per criterion and overall (1.0: every elegant episode ranked first, 0.5: chance). "
        "Use episodes the critic was not trained on. Writes JSON and Markdown.",
    )
    parser.add_argument("--policy.path", dest="policy", type=Path, required=True,
                        help="a jiti checkpoint folder (critic + its base), e.g. outputs/critic/checkpoints/last/"
                        "pretrained_model")
    parser.add_argument("--dataset.root", dest="root", type=Path, required=True,
                        help="a dataset written by lerobot-jiti-collect (its meta/elegance_episodes.json holds the "
                        "monitors' verdicts)")
    parser.add_argument("--window", type=int, default=20,
                        help="frames before each episode's key moment whose chunks are scored (20 = 1 s at 20 fps)")
    parser.add_argument("--batch_size", type=int, default=64, help="frames scored per forward pass")
    parser.add_argument("--output", type=Path, default=None,
                        help="write the JSON here (and the Markdown table beside it, .md)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    try:
        from lerobot_jiti.critic.ranking import ranking_check
        from lerobot_jiti.critic.ranking import to_markdown as rank_markdown

        result = ranking_check(args.policy, args.root, window=args.window, batch_size=args.batch_size)
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    _emit(args.output, result, rank_markdown(result))


def _int_list(text: str, flag: str) -> list[int]:
    """`0,3,5` or `0-4` (inclusive) or a mix: the integers listed, refused with the flag's name otherwise."""
    values: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.strip().partition("-")
            values += list(range(int(low), int(high) + 1)) if high else [int(low)]
    except ValueError:
        raise ValueError(f"{flag} must list integers, e.g. 0,2,5 or 0-4; got {text!r}") from None
    if not values:
        raise ValueError(f"{flag} lists nothing; e.g. 0-4")
    return values


#: the simulation options of `branch` and their defaults (None in the parser, so that --rescore can refuse them)
_BRANCH_RUN_DEFAULTS = {"suite": "libero_elegant", "task_ids": "0", "init_states": "0-2", "branch_steps": "48,120",
                        "seed": 1000, "env_init_states": True, "repeats": 1}


def branch_main(argv: list[str]) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-report branch",
        renamed={"--policy": "--policy.path", "--task_ids": "--env.task_ids"},
        description="Does a jiti checkpoint's critic choose well among the N candidates of ONE state? In LIBERO-"
        "Elegant, the base runs alone up to each branch step; there the checkpoint proposes its N candidates, N "
        "copies of the simulation execute one each and the base finishes every copy; the env's verdicts say which "
        "candidates ended elegant / successful. Reports, per task and overall, the elegant and task success of the "
        "critic's choice (argmax Q) against a random candidate, the worst-Q one and the best any reached, and the "
        "within-state AUC (0.5: Q cannot tell the candidates apart by how they end). Writes JSON and Markdown, and "
        "the branches' critic inputs beside them (the training data of lerobot-train --policy.branch_data). "
        "Costs N continuations per branch (R N with --repeats R; the state observation only); --rescore scores a recorded run again "
        "with another critic in seconds.",
    )
    parser.add_argument("--policy.path", dest="policy", type=Path, required=True,
                        help="a jiti checkpoint folder with its base (e.g. one written by lerobot-jiti-calibrate "
                        "--embed_base)")
    parser.add_argument("--env.task", dest="suite", default=None,
                        help="the LIBERO-Elegant suite (libero_elegant, libero_elegant_seen, libero_elegant_unseen; "
                        "default libero_elegant)")
    parser.add_argument("--env.task_ids", dest="task_ids", default=None,
                        help="the suite's tasks by position, e.g. 0-7 or 0,3 (default 0)")
    parser.add_argument("--init_states", default=None,
                        help="init states of each task, e.g. 0-4 or 0,7 (default 0-2)")
    parser.add_switch("--env.init_states", default=None,
                      help="LIBERO's fixed init states, those lerobot-eval evaluates on (the default); false: each "
                      "--init_states id lays the scene out from its own seed (as lerobot-eval --env.init_states=false), "
                      "e.g. 1000-1099 for critic training data (lerobot-train --policy.branch_data) on layouts no "
                      "evaluation uses")
    parser.add_argument("--branch_steps", default=None,
                        help="env steps at which to branch (decision steps: multiples of the base's n_action_steps; "
                        "default 48,120)")
    parser.add_argument("--num_candidates", type=int, default=None,
                        help="candidates per branch (default: the checkpoint's num_candidates)")
    parser.add_argument("--candidate_noise_scale", type=float, default=None,
                        help="spread of the proposed candidates' initial noise relative to the base's (default: the "
                        "checkpoint's --policy.candidate_noise_scale, normally 1): candidate 0 and the trunk stay the "
                        "base's own, so runs that differ only in it branch at the same states and can be compared "
                        "state by state (e.g. 1.5 asks whether wider candidates differ more in how they end)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the base's and the candidates' noise "
                        "(default 1000)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="continuations of every candidate from its branch state (default 1): the base's noise "
                        "differs each time, so with R > 1 each candidate's outcome is a rate over R draws, which "
                        "makes the AUC less noisy and gives lerobot-train --policy.branch_data graded pairs; costs "
                        "R times the simulation")
    parser.add_argument("--env.episode_length", dest="episode_length", type=int, default=None,
                        help="step limit of every episode, trunk included (default: each task's own, as in "
                        "lerobot-eval); shorter only for a quick look, since it judges unfinished tasks as failures")
    parser.add_argument("--rescore", default=None,
                        help="branching results (--output JSONs of one setting, comma-separated) to score again, "
                        "together, with --policy.path's critic instead of simulating: the outcomes do not depend on "
                        "the critic, so this is exact (e.g. a critic trained on other branches, checked on these); "
                        "the simulation options are refused with it")
    parser.add_argument("--output", type=Path, default=None,
                        help="write the JSON here (and the Markdown table beside it, .md; the critic inputs, "
                        ".inputs.safetensors) after every trunk; run again with the same settings to continue after "
                        "the trunks it holds")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    flags = {"suite": "--env.task", "task_ids": "--env.task_ids", "init_states": "--init_states",
             "branch_steps": "--branch_steps", "seed": "--seed", "env_init_states": "--env.init_states",
             "num_candidates": "--num_candidates", "episode_length": "--env.episode_length",
             "repeats": "--repeats", "candidate_noise_scale": "--candidate_noise_scale"}
    simulation = list(flags)
    from lerobot_jiti.policies.jiti.configuration_jiti import JitiSettingsError

    try:
        from lerobot_jiti.critic.branching import branching_check, rescore_branches
        from lerobot_jiti.critic.branching import to_markdown as branch_markdown

        if args.rescore is not None:
            typed = [name for name in simulation if getattr(args, name) is not None]
            if typed:
                raise ValueError(f"--rescore scores recorded branches and simulates nothing, so {flags[typed[0]]} would be "
                                 "silently ignored: remove it (the recorded run's settings apply)")
            result = rescore_branches(args.policy, [Path(p.strip()) for p in args.rescore.split(",") if p.strip()],
                                      args.output)
        else:
            for name, default in _BRANCH_RUN_DEFAULTS.items():
                if getattr(args, name) is None:
                    setattr(args, name, default)
            if args.episode_length is not None and args.episode_length < 1:
                raise ValueError(f"--env.episode_length must be at least 1, got {args.episode_length}")
            if args.num_candidates is not None and args.num_candidates < 2:
                raise ValueError(f"--num_candidates must be at least 2 to compare candidates, got "
                                 f"{args.num_candidates}")
            result = branching_check(args.policy, args.suite, _int_list(args.task_ids, "--env.task_ids"),
                                     _int_list(args.init_states, "--init_states"),
                                     _int_list(args.branch_steps, "--branch_steps"), args.num_candidates, args.seed,
                                     args.episode_length, args.output, args.env_init_states, args.repeats,
                                     args.candidate_noise_scale)
    except (FileNotFoundError, ValueError, JitiSettingsError) as err:  # a refused checkpoint setting, too
        parser.error(str(err))
    print(branch_markdown(result), end="")  # --output was written after every trunk


def card_main(argv: list[str]) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-report card",
        description="Write a jiti checkpoint's model card (its README.md, what `hf upload` publishes) again from the "
        "checkpoint's own config (base, reward scheme, calibrated tau / k), with the figures of a `lerobot-jiti-report "
        "compare` result as its Evaluation section. The README is replaced atomically; nothing else changes.",
    )
    parser.add_argument("--policy.path", dest="policy", type=Path, required=True,
                        help="the jiti checkpoint folder whose README.md to write (e.g. one written by "
                        "lerobot-jiti-calibrate --save)")
    parser.add_argument("--results", type=Path, default=None,
                        help="the JSON that `lerobot-jiti-report compare --output` wrote for this checkpoint's "
                        "variants (default: none, the card says it is not evaluated yet)")
    args = parser.parse_args(argv)
    from lerobot_jiti.policies.jiti.model_card import write_model_card

    try:
        comparison = None
        if args.results is not None:
            try:
                comparison = json.loads(args.results.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise ValueError(f"--results {args.results} is not a readable JSON file ({err}): pass the --output "
                                 "of `lerobot-jiti-report compare`") from None
        path = write_model_card(args.policy, comparison)
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    print(path)


SUBCOMMANDS = {"branch": branch_main, "card": card_main, "compare": compare_main, "curve": curve_main, "fit": fit_main,
               "rank": rank_main}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] and argv[0] in SUBCOMMANDS:
        SUBCOMMANDS[argv[0]](argv[1:])
        return
    parser = FlagParser(
        prog="lerobot-jiti-report",
        description="Per-task success (SR), Elegant Success Rate (ESR) and per-criterion violation rates of a "
        "lerobot-eval run on --env.type=libero_elegant (on any other env: the success lerobot-eval recorded per "
        "task); for the jiti policy its intervention summary (interventions per episode, rate, decision latency). "
        "Sub-commands (each with --help): `compare` (variants on paired episodes, McNemar tests), `curve` (a "
        "learning curve from per-checkpoint evaluations), `fit` (checkpoints' sampled chunks against a dataset), `rank` (a critic's AUC, elegant vs violating chunks), "
        "`branch` (does the critic pick, among one state's candidates, those that end elegant? by simulation), "
        "`card` (a checkpoint's model card with a `compare` result's figures).",
    )
    parser.add_argument("eval_dir", type=Path, help="the --output_dir of the lerobot-eval run")
    parser.add_argument(
        "--plot_episodes",
        type=int,
        nargs="*",
        default=[],
        help="indices of jiti episodes whose q trace to plot (q_trace_<n>.png, interventions marked)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    try:
        report = build_report(args.eval_dir)
        plots = plot_q_traces(args.eval_dir, args.plot_episodes)
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    (args.eval_dir / "report.json").write_text(json.dumps(report, indent=2))
    markdown = to_markdown(report)
    (args.eval_dir / "report.md").write_text(markdown)
    print(markdown, end="")
    for path in plots:
        print(f"plot: {path}")


if __name__ == "__main__":
    main()
