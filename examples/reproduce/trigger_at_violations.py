"""Did JITI's trigger fire before the elegance violations? Reads one stage-5 task folder of a jiti run.

For every violation of a successful episode (`libero_elegant_episodes.jsonl`, with the env step it was
detected at) this prints the trigger's signal dq = |q_t - mean(last k)|, its sign (q_t - mean(last k): did the
value fall or rise?) and the intervention flags at the `--window` decisions that preceded it
(`jiti_episodes.jsonl`), then, per criterion and check, how many violations had an intervention among those
decisions and the mean of the signed change over them, and dq per phase of the episode (mean over all episodes).

Episodes are matched the way lerobot-eval hands LIBERO init states to its vector env: env `row` of batch
`episode_batch` plays init state `episode_batch * batch_size + row` (batch_size = the rows of a batch).

    python examples/reproduce/trigger_at_violations.py outputs/reproduce/eval/jiti/tasks/0 --tau 1.514
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from pathlib import Path

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.report.cli import read_jsonl


def signed_change(q: list[float], index: int, history_window: int) -> float:
    """q_t - mean of the k values before it (0 at the first decision): the trigger's dq with its sign."""
    history = q[max(0, index - history_window):index]
    return q[index] - statistics.mean(history) if history else 0.0


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(prog="trigger_at_violations.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("task_dir", type=Path, help="a stage-5 task folder: eval/<variant>/tasks/<id>")
    parser.add_argument("--tau", type=float, required=True, help="the checkpoint's calibrated threshold (tau.json)")
    parser.add_argument("--window", type=int, default=4, help="decisions before each violation to look at")
    parser.add_argument("--phase_steps", type=int, default=40, help="env steps per phase in the dq-by-phase table")
    parser.add_argument("--history_window", type=int, default=5, help="the checkpoint's k (tau.json), for the sign")
    args = parser.parse_args(argv)

    decisions = read_jsonl(args.task_dir / "jiti_episodes.jsonl")
    batch_size = max(d["row"] for d in decisions) + 1
    by_init_state = {d["episode_batch"] * batch_size + d["row"]: d for d in decisions}
    caught: dict[str, list[bool]] = defaultdict(list)
    change: dict[str, list[float]] = defaultdict(list)
    for episode in read_jsonl(args.task_dir / "libero_elegant_episodes.jsonl"):
        if not episode["task_success"]:
            continue
        log = by_init_state[episode["init_state"]]
        for violation in episode["violations"]:
            before = [i for i, step in enumerate(log["steps"]) if step <= violation["step"]][-args.window:]
            dq = [round(log["dq"][i], 2) for i in before]
            signed = [round(signed_change(log["q"], i, args.history_window), 2) for i in before]
            intervened = [bool(log["intervened"][i]) for i in before]
            caught[f"{violation['criterion']} / {violation['check']}"].append(any(intervened))
            change[f"{violation['criterion']} / {violation['check']}"] += signed
            print(f"init {episode['init_state']:2d} {violation['criterion']:15s} {violation['check']:20s} "
                  f"step {violation['step']:3d}  dq {dq}  q - mean {signed}  intervened {[int(x) for x in intervened]}")
    print(f"\nviolations with an intervention in the {args.window} decisions before (tau = {args.tau}), and the mean "
          "of q - mean(last k) over those decisions:")
    for check, flags in sorted(caught.items()):
        print(f"  {check:36s} {sum(flags):2d} of {len(flags)}   {statistics.mean(change[check]):+6.2f}")
    by_phase: dict[int, list[float]] = defaultdict(list)
    rate: dict[int, list[bool]] = defaultdict(list)
    for log in decisions:
        for step, dq, intervened in zip(log["steps"], log["dq"], log["intervened"], strict=True):
            by_phase[step // args.phase_steps].append(dq)
            rate[step // args.phase_steps].append(bool(intervened))
    print("\nenv steps   mean dq   interventions")
    for phase in sorted(by_phase):
        start = phase * args.phase_steps
        print(f"{start:3d}-{start + args.phase_steps - 1:3d}   {statistics.mean(by_phase[phase]):7.2f}"
              f"   {100 * sum(rate[phase]) / len(rate[phase]):5.1f} %")


if __name__ == "__main__":
    main()
