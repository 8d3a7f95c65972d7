"""Where in the episode does the candidate decide? Repeated-branch statistics per branch step.

Reads the `lerobot-jiti-report branch --repeats R` outputs (stage 4c with `BRANCH_REPEATS`) in the given folders,
pools their branches by branch step and prints, per step and over all of them, the elegant-success figures of
`critic/branching.py`: branches, mixed branches, `candidate_variance_share`, the rate of the critic's choice, of
a random candidate, of the base's own chunk (candidate 0) and `other_draws_choice`, with bootstrap 95 % intervals
(over branches) of other_draws_choice minus random (a lower bound on what choosing by the candidates' chances gains
at those states over a random candidate) and minus the base's chunk (over what the base executes there: JITI's
reference, the one that differs from random when the candidates' noise is scaled, `BRANCH_NOISE_SCALE`).

    python examples/reproduce/branch_by_step.py outputs/reproduce60k/branch_data_r3 outputs/reproduce60k/branch_data_mid_r3
    python examples/reproduce/branch_by_step.py outputs/reproduce60k/branch_data_mid_r3 --steps 152

Each row also gives the median `candidate_spread` of its states (how far the candidates stray from the base's chunk,
from the critic inputs stage 4c saves beside each JSON); `--group_by spread` pools the branches by that spread
instead of by step, to see how much the candidate decides where the candidates differ.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.critic.branching import (
    Branch,
    branch_inputs_path,
    branch_key,
    branch_statistics,
    candidate_spread,
    other_draws_choice,
    read_branches,
)

#: the `--group_by spread` bins of `candidate_spread` (normalized action units): (label, low, high)
SPREAD_BINS = (("< 0.001", 0.0, 1e-3), ("0.001-0.01", 1e-3, 1e-2), ("0.01-0.05", 1e-2, 5e-2),
               (">= 0.05", 5e-2, np.inf))


def read_folders(folders: list[Path]) -> tuple[list[Branch], list[float | None]]:
    """Every branch of the branching JSON files in `folders` (files without branches are skipped), and each one's
    `candidate_spread` (None where its critic inputs file is missing)."""
    from safetensors.torch import load_file

    branches: list[Branch] = []
    spreads: list[float | None] = []
    for folder in folders:
        files = sorted(folder.glob("*.json"))
        if not files:
            raise SystemExit(f"{folder} holds no branching JSON: pass stage 4c's BRANCH_DATA_DIR folders")
        for file in files:
            data = json.loads(file.read_text())
            if "branches" not in data:
                continue
            found = read_branches(data["branches"])
            inputs = load_file(branch_inputs_path(file)) if branch_inputs_path(file).is_file() else {}
            branches += found
            spreads += [candidate_spread(inputs[key]) if (key := f"{branch_key(b.task, b.init_state, b.step)}/candidates")
                        in inputs else None for b in found]
    return branches, spreads


def random_rate(branches: list[Branch], verdict: str) -> float:
    """The mean over branches of the candidates' mean rate: what a random candidate reaches (`branch_statistics`'
    random_choice, without its other figures: the bootstrap needs it per resample)."""
    return float(np.mean([np.mean([o.count(verdict) / len(o.continuations) for o in b.outcomes]) for b in branches]))


def base_chunk_rate(branches: list[Branch], verdict: str) -> float:
    """The mean over branches of candidate 0's rate, the base's own chunk (`branch_statistics`' base_chunk)."""
    return float(np.mean([b.outcomes[0].count(verdict) / len(b.outcomes[0].continuations) for b in branches]))


def gain_interval(branches: list[Branch], verdict: str, resamples: int, seed: int,
                  reference: Callable[[list[Branch], str], float] = random_rate) -> tuple[float, float]:
    """Bootstrap 95 % interval (branches resampled) of other_draws_choice - reference (random, or the base's chunk)."""
    rng = np.random.default_rng(seed)
    gains = []
    for _ in range(resamples):
        sample = [branches[i] for i in rng.integers(len(branches), size=len(branches))]
        gains.append(other_draws_choice(sample, verdict) - reference(sample, verdict))
    low, high = np.percentile(gains, [2.5, 97.5])
    return float(low), float(high)


def step_rows(branches: list[Branch], verdict: str = "elegant_success", resamples: int = 2000,
              seed: int = 0, spreads: list[float | None] | None = None, group_by: str = "step") -> list[dict]:
    """One row per branch step (or `SPREAD_BINS` bin, `group_by="spread"`) and one for all branches: the
    figures the module docstring lists; `spreads` (one per branch, or None) gives each row its median spread."""
    spreads = [None] * len(branches) if spreads is None else spreads
    grouped: dict[str, list[int]] = defaultdict(list)
    for i, branch in enumerate(branches):
        if group_by == "step":
            grouped[str(branch.step)].append(i)
        elif spreads[i] is not None:
            grouped[next(label for label, low, high in SPREAD_BINS if low <= spreads[i] < high)].append(i)
    if group_by == "step":
        order = sorted(grouped, key=int)
    else:
        if not grouped:
            raise SystemExit("--group_by spread needs the critic inputs stage 4c saves beside each JSON "
                             "(<name>.inputs.safetensors); none was found")
        order = [label for label, _, _ in SPREAD_BINS if label in grouped]
    rows = []
    for name, indices in [*((name, grouped[name]) for name in order), ("all", list(range(len(branches))))]:
        members = [branches[i] for i in indices]
        known = [spreads[i] for i in indices if spreads[i] is not None]
        figures = branch_statistics(members)["overall"][verdict]
        if "other_draws_choice" not in figures:
            raise SystemExit("these branches were continued once: run stage 4c with BRANCH_REPEATS >= 2")
        low, high = gain_interval(members, verdict, resamples, seed)
        base_low, base_high = gain_interval(members, verdict, resamples, seed, base_chunk_rate)
        rows.append({"group": name, "branches": len(members), "mixed": figures["mixed_branches"],
                     "spread_median": float(np.median(known)) if known else None,
                     "variance_share": figures["candidate_variance_share"], "critic": figures["critic_choice"],
                     "random": figures["random_choice"], "base_chunk": figures["base_chunk"],
                     "other_draws": figures["other_draws_choice"],
                     "gain": figures["other_draws_choice"] - figures["random_choice"], "gain_low": low,
                     "gain_high": high, "gain_over_base": figures["other_draws_choice"] - figures["base_chunk"],
                     "gain_over_base_low": base_low, "gain_over_base_high": base_high,
                     "auc_within_state": figures["auc_within_state"]})
    return rows


def to_markdown(rows: list[dict], group_by: str = "step") -> str:
    cell = lambda value, spec: "-" if value is None else format(value, spec)  # noqa: E731
    lines = [f"| {'step' if group_by == 'step' else 'candidate spread'} | branches | median spread | mixed | variance "
             "share | critic | random | base's chunk | other draws | gain over random (95 %) | gain over the base's "
             "chunk (95 %) | AUC within state |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['group']} | {r['branches']} | {cell(r['spread_median'], '.4f')} | {r['mixed']} | "
                     f"{cell(r['variance_share'], '.2f')} | {r['critic']:.3f} | {r['random']:.3f} | "
                     f"{r['base_chunk']:.3f} | {r['other_draws']:.3f} | "
                     f"{r['gain']:+.3f} [{r['gain_low']:+.3f}, {r['gain_high']:+.3f}] | {r['gain_over_base']:+.3f} "
                     f"[{r['gain_over_base_low']:+.3f}, {r['gain_over_base_high']:+.3f}] | "
                     f"{cell(r['auc_within_state'], '.2f')} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(prog="branch_by_step.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", type=Path, nargs="+", help="stage 4c output folders (BRANCH_DATA_DIR) of runs "
                        "with BRANCH_REPEATS >= 2")
    parser.add_argument("--verdict", default="elegant_success", choices=["elegant_success", "task_success"],
                        help="the outcome the figures are about")
    parser.add_argument("--steps", default=None, help="only these branch steps, comma-separated (e.g. 152): to set "
                        "two runs against each other on the states they share")
    parser.add_argument("--group_by", default="step", choices=["step", "spread"],
                        help="pool the branches by branch step, or by how far their candidates stray from the base's "
                        "chunk (candidate_spread bins, normalized action units)")
    parser.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples of the gains' intervals")
    parser.add_argument("--output", type=Path, default=None, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    branches, spreads = read_folders(args.folders)
    if args.steps is not None:
        try:
            steps = {int(step) for step in args.steps.split(",") if step.strip()}
        except ValueError:
            parser.error(f"--steps must list env steps, e.g. 152 or 120,152; got {args.steps!r}")
        kept = [i for i, branch in enumerate(branches) if branch.step in steps]
        branches, spreads = [branches[i] for i in kept], [spreads[i] for i in kept]
        if not branches:
            parser.error(f"no branch of {', '.join(map(str, args.folders))} is at --steps {args.steps}")
    rows = step_rows(branches, args.verdict, args.resamples, spreads=spreads, group_by=args.group_by)
    print(to_markdown(rows, args.group_by), end="")
    if args.output is not None:
        args.output.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
