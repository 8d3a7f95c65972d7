"""Where in the episode does the candidate decide? Repeated-branch statistics per branch step.

Reads the `lerobot-jiti-report branch --repeats R` outputs (stage 4c with `BRANCH_REPEATS`) in the given folders,
pools their branches by branch step and prints, per step and over all of them, the elegant-success figures of
`critic/branching.py`: branches, mixed branches, `candidate_variance_share`, the rate of the critic's choice, of
a random candidate and `other_draws_choice`, with a bootstrap 95 % interval (over branches) of other_draws_choice
minus random: a lower bound on what choosing by the candidates' chances gains at those states.

    python examples/reproduce/branch_by_step.py outputs/reproduce60k/branch_data_r3 outputs/reproduce60k/branch_data_mid_r3
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.critic.branching import Branch, other_draws_choice, branch_statistics, read_branches


def read_folders(folders: list[Path]) -> list[Branch]:
    """Every branch of the branching JSON files in `folders` (files without branches are skipped)."""
    branches: list[Branch] = []
    for folder in folders:
        files = sorted(folder.glob("*.json"))
        if not files:
            raise SystemExit(f"{folder} holds no branching JSON: pass stage 4c's BRANCH_DATA_DIR folders")
        for file in files:
            data = json.loads(file.read_text())
            if "branches" in data:
                branches += read_branches(data["branches"])
    return branches


def random_rate(branches: list[Branch], verdict: str) -> float:
    """The mean over branches of the candidates' mean rate: what a random candidate reaches (`branch_statistics`'
    random_choice, without its other figures: the bootstrap needs it per resample)."""
    return float(np.mean([np.mean([o.count(verdict) / len(o.continuations) for o in b.outcomes]) for b in branches]))


def gain_interval(branches: list[Branch], verdict: str, resamples: int, seed: int) -> tuple[float, float]:
    """Bootstrap 95 % interval (branches resampled) of other_draws_choice - random."""
    rng = np.random.default_rng(seed)
    gains = []
    for _ in range(resamples):
        sample = [branches[i] for i in rng.integers(len(branches), size=len(branches))]
        gains.append(other_draws_choice(sample, verdict) - random_rate(sample, verdict))
    low, high = np.percentile(gains, [2.5, 97.5])
    return float(low), float(high)


def step_rows(branches: list[Branch], verdict: str = "elegant_success", resamples: int = 2000,
              seed: int = 0) -> list[dict]:
    """One row per branch step and one for all branches: the figures the module docstring lists."""
    by_step: dict[str, list[Branch]] = defaultdict(list)
    for branch in branches:
        by_step[str(branch.step)].append(branch)
    groups = [*sorted(by_step.items(), key=lambda item: int(item[0])), ("all", branches)]
    rows = []
    for name, members in groups:
        figures = branch_statistics(members)["overall"][verdict]
        if "other_draws_choice" not in figures:
            raise SystemExit("these branches were continued once: run stage 4c with BRANCH_REPEATS >= 2")
        low, high = gain_interval(members, verdict, resamples, seed)
        rows.append({"step": name, "branches": len(members), "mixed": figures["mixed_branches"],
                     "variance_share": figures["candidate_variance_share"], "critic": figures["critic_choice"],
                     "random": figures["random_choice"], "other_draws": figures["other_draws_choice"],
                     "gain": figures["other_draws_choice"] - figures["random_choice"], "gain_low": low,
                     "gain_high": high, "auc_within_state": figures["auc_within_state"]})
    return rows


def to_markdown(rows: list[dict]) -> str:
    cell = lambda value, spec: "-" if value is None else format(value, spec)  # noqa: E731
    lines = ["| step | branches | mixed | variance share | critic | random | other draws | gain over random (95 %) "
             "| AUC within state |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['step']} | {r['branches']} | {r['mixed']} | {cell(r['variance_share'], '.2f')} | "
                     f"{r['critic']:.3f} | {r['random']:.3f} | {r['other_draws']:.3f} | {r['gain']:+.3f} "
                     f"[{r['gain_low']:+.3f}, {r['gain_high']:+.3f}] | {cell(r['auc_within_state'], '.2f')} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(prog="branch_by_step.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", type=Path, nargs="+", help="stage 4c output folders (BRANCH_DATA_DIR) of runs "
                        "with BRANCH_REPEATS >= 2")
    parser.add_argument("--verdict", default="elegant_success", choices=["elegant_success", "task_success"],
                        help="the outcome the figures are about")
    parser.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples of the gain's interval")
    parser.add_argument("--output", type=Path, default=None, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    rows = step_rows(read_folders(args.folders), args.verdict, args.resamples)
    print(to_markdown(rows), end="")
    if args.output is not None:
        args.output.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
