"""`lerobot-jiti-bench`: benchmark figures as one JSON object per sub-command (keys say what they measure).

    lerobot-jiti-bench sampling [--base smolvla|pi05|pi0|groot] [--size tiny|real] [--candidates 1,4,8,16] [--repeats R] [--output FILE]
    lerobot-jiti-bench env [--state_steps S] [--pixel_steps P] [--repeats R] [--output FILE]
    lerobot-jiti-bench training [--repeats R] [--batch_size B] [--base smolvla|pi05|pi0] [--base_size tiny|smolvla] [--device D] [--output FILE]
    lerobot-jiti-bench rollout [--decisions D] [--base_size tiny|smolvla] [--num_candidates N] [--device D] [--output FILE]
    lerobot-jiti-bench dataloading [--dataset.root DIR] [--samples S] [--repeats R] [--output FILE]
    lerobot-jiti-bench help [--repeats R] [--output FILE]
    lerobot-jiti-bench all [--output_dir DIR] [--reuse FILE ...] [--base_size tiny|smolvla] [--repeats R] [--decisions D]

`sampling`: decision latency of naive replication vs the shared prefix for N = 1, 4, 8, 16 candidates, the
critic's overhead on a non-intervening decision and an intervening N = 8 decision over the base's own, for a
SmolVLA, pi0.5 or pi0 base, tiny or at the published sizes (see `lerobot_jiti.bench.sampling`). `training`: critic update
steps per second with and without the feature cache (see `lerobot_jiti.bench.training`). `env`: LIBERO-Elegant
step time with and without the constraint monitors (see `lerobot_jiti.bench.env`). `rollout`: decision latency
of modes off / jiti / full in lerobot-rollout's synchronous loop on so100_sim (see `lerobot_jiti.bench.rollout`).
`dataloading`: time per diffusion training sample from LeRobot's dataset reader vs lerobot-jiti-train's
in-memory columns (see `lerobot_jiti.bench.dataloading`). `help`: `--help` wall time of every plugin tool
and sub-command, beside `lerobot-train --help` (see `lerobot_jiti.bench.help_time`).
`all`: every one of them (or the reused JSON of earlier runs) into `benchmarks.json` + `benchmarks.md` (see
`lerobot_jiti.bench.summary`). Times are medians in
milliseconds on the machine named in the output; ratios are computed within one run.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.bench.dataloading import DEFAULT_SAMPLES


def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-bench",
        description="Measure lerobot-jiti's speed figures; each sub-command prints one JSON object.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sampling = sub.add_parser(
        "sampling",
        help="decision latency for N = 1, 4, 8, 16: naive replication vs shared prefix, critic overhead, and an "
        "intervening N = 8 decision over the base decision",
    )
    sampling.add_argument("--base", choices=("smolvla", "pi05", "pi0", "groot"), default="smolvla",
                          help="random-weight base policy: SmolVLA, pi0.5, pi0 or GR00T N1.7 (LeRobot's classes; default "
                          "smolvla)")
    sampling.add_argument("--size", choices=("tiny", "real"), default="tiny",
                          help="tiny (seconds on a CPU) or real: the published sizes (SmolVLA ~0.45 B parameters; "
                          "pi0 / pi0.5 ~3.5 B, ~14 GB of memory in fp32, minutes per decision on a laptop CPU; GR00T: "
                          "tiny only)")
    sampling.add_argument("--candidates", default="1,4,8,16",
                          help="comma-separated candidate counts N to time (default 1,4,8,16; fewer for real sizes)")
    training = sub.add_parser(
        "training",
        help="critic update steps/s (forward + backward + optimizer + target update) with and without the "
        "feature cache",
    )
    training.add_argument("--batch_size", type=int, default=32, help="training batch size (the paper: 32)")
    training.add_argument("--base", choices=("smolvla", "pi05", "pi0"), default="smolvla",
                          help="random-weight base whose frozen features the critic trains on (pi05 / pi0: LeRobot's "
                          "classes at tiny sizes; default smolvla)")
    env = sub.add_parser(
        "env", help="LIBERO-Elegant step time with and without the constraint monitors, state-only steps/s"
    )
    env.add_argument("--state_steps", type=int, default=200, help="timed steps of the state-only env")
    env.add_argument("--pixel_steps", type=int, default=30, help="timed steps of the 2-camera env")
    rollout = sub.add_parser(
        "rollout", help="decision latency of modes off / jiti / full in lerobot-rollout's loop on so100_sim"
    )
    rollout.add_argument("--decisions", type=int, default=8, help="timed decisions per mode (after one warm-up)")
    rollout.add_argument("--num_candidates", type=int, default=8, help="candidates N of jiti / full decisions")
    rollout.add_argument("--fps", type=float, default=30.0, help="control rate whose tick budget is checked")
    rollout.add_argument("--camera_size", default="640x480",
                         help="WIDTHxHEIGHT of both cameras (SO-100 recordings are usually 640x480)")
    dataloading = sub.add_parser(
        "dataloading",
        help="ms per training sample (2 observation + 16 action rows): LeRobot's reader vs lerobot-jiti-train's "
        "in-memory columns",
    )
    dataloading.add_argument("--dataset.root", dest="dataset_root", type=Path, default=None,
                             help="a local LeRobot dataset to read (default: a synthetic state-only dataset)")
    dataloading.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, help="random items read per timed pass")
    help_time = sub.add_parser(
        "help", help="--help wall time (s) of every lerobot-jiti-* tool and sub-command, and of lerobot-train"
    )
    everything = sub.add_parser(
        "all", help="run every benchmark (or reuse earlier JSON) into one benchmarks.json + benchmarks.md"
    )
    everything.add_argument("--output_dir", type=Path, default=Path("docs/bench"),
                            help="where benchmarks.json and benchmarks.md are written")
    everything.add_argument("--reuse", type=Path, nargs="*", default=[],
                            help="JSON files of earlier `lerobot-jiti-bench <command> --output` runs to include "
                            "instead of re-measuring that benchmark (e.g. a real-size or GPU run)")
    everything.add_argument("--decisions", type=int, default=8, help="rollout: timed decisions per mode")
    everything.add_argument("--state_steps", type=int, default=200, help="env: timed state-only steps")
    everything.add_argument("--pixel_steps", type=int, default=30, help="env: timed 2-camera steps")
    for command in (training, rollout, everything):
        command.add_argument(
            "--base_size",
            choices=("tiny", "smolvla"),
            default="tiny",
            help="random-weight SmolVLA base: 'tiny' (seconds on a CPU) or 'smolvla' (the real SmolVLA's "
            "dimensions: minutes on a CPU)",
        )
        command.add_argument("--device", default="cpu", help="torch device of the policy (cpu, cuda, ...)")
    for command in (sampling, training, env, dataloading, help_time, everything):
        command.add_argument("--repeats", type=int, default=10, help="timed repetitions per figure (median)")
    for command in (sampling, training, env, rollout, dataloading, help_time):
        command.add_argument("--output", type=Path, default=None, help="also write the JSON to this file")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    if getattr(args, "repeats", 1) < 1:
        parser.error("--repeats must be >= 1")
    if args.command == "all":
        _run_all(parser, args)
        return
    if args.command == "rollout":
        try:
            width, height = (int(v) for v in args.camera_size.lower().split("x"))
        except ValueError:
            parser.error(f"--camera_size must be WIDTHxHEIGHT, e.g. 640x480 (got {args.camera_size!r})")
        if args.decisions < 1 or args.num_candidates < 2 or args.fps <= 0:
            parser.error("--decisions must be >= 1, --num_candidates >= 2 and --fps > 0")
        from lerobot_jiti.bench.rollout import bench_rollout

        result = bench_rollout(args.decisions, args.base_size, args.num_candidates, args.device, args.fps,
                               (width, height))
    elif args.command == "sampling":
        from lerobot_jiti.bench.sampling import bench_sampling

        try:
            counts = tuple(int(n) for n in args.candidates.split(","))
        except ValueError:
            counts = ()
        if not counts or min(counts) < 1:
            parser.error(f"--candidates must be comma-separated counts >= 1, e.g. 1,8 (got {args.candidates!r})")
        if args.base == "groot" and args.size != "tiny":
            parser.error("--base groot is benchmarked at --size tiny only: no published-size GR00T is built offline")
        result = bench_sampling(args.repeats, args.base, args.size, counts)
    elif args.command == "dataloading":
        if args.samples < 1:
            parser.error("--samples must be >= 1")
        if args.dataset_root is not None and not (args.dataset_root / "meta" / "info.json").is_file():
            parser.error(f"--dataset.root {args.dataset_root} is not a LeRobot dataset (no meta/info.json)")
        from lerobot_jiti.bench.dataloading import bench_dataloading

        result = bench_dataloading(args.samples, args.repeats, args.dataset_root)
    elif args.command == "help":
        from lerobot_jiti.bench.help_time import bench_help

        result = bench_help(args.repeats)
    elif args.command == "env":
        from lerobot_jiti.bench.env import bench_env

        result = bench_env(args.state_steps, args.pixel_steps, args.repeats)
    else:
        if args.batch_size < 1:
            parser.error("--batch_size must be >= 1")
        from lerobot_jiti.bench.training import bench_training, check_base

        try:
            check_base(args.base, args.base_size)
        except ValueError as error:
            parser.error(str(error))
        result = bench_training(args.repeats, args.batch_size, args.base_size, args.device, args.base)
    text = json.dumps(result, indent=2)
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text + "\n")
    print(text)


def _run_all(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """`all`: measure what --reuse does not cover, write the two files, print the Markdown."""
    from lerobot_jiti.bench.dataloading import bench_dataloading
    from lerobot_jiti.bench.env import bench_env
    from lerobot_jiti.bench.rollout import bench_rollout
    from lerobot_jiti.bench.sampling import bench_sampling
    from lerobot_jiti.bench.summary import collect, load_runs, write_summary
    from lerobot_jiti.bench.training import bench_training

    if args.decisions < 1 or args.state_steps < 1 or args.pixel_steps < 1:
        parser.error("--decisions, --state_steps and --pixel_steps must be >= 1")
    try:
        reused = load_runs(args.reuse)
    except ValueError as error:
        parser.error(str(error))
    size = args.base_size
    runners = {
        ("sampling", "smolvla-tiny"): lambda: bench_sampling(args.repeats),
        ("training", size): lambda: bench_training(args.repeats, 32 if size == "tiny" else 4, size, args.device),
        ("env", "-"): lambda: bench_env(args.state_steps, args.pixel_steps, args.repeats),
        ("rollout", size): lambda: bench_rollout(args.decisions, size, 8, args.device, 30.0, (640, 480)),
        ("dataloading", "-"): lambda: bench_dataloading(DEFAULT_SAMPLES, args.repeats),
    }
    folder, markdown = write_summary(collect(runners, reused), args.output_dir)
    print(markdown)
    print(f"written: {folder / 'benchmarks.json'} and {folder / 'benchmarks.md'}")


if __name__ == "__main__":
    main()
