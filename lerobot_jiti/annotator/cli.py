"""`lerobot-jiti-annotator`: label elegance segments of any LeRobotDataset in the browser, and check the rewards.

    lerobot-jiti-annotator --dataset.repo_id=alice/so100_carrot [--dataset.root=...]   # the web app
    lerobot-jiti-annotator plot --dataset.repo_id=... --output_dir=plots/             # PNGs for reports

The dataset is only read. Labels go to a segments file in this user's data folder
(`~/.local/share/lerobot-jiti/annotations/<dataset folder>-<hash>.elegance_segments.json`, see
`lerobot_jiti.user_dirs`; logged at start-up), or to `--segments`; an existing one is loaded, otherwise labelling starts from the dataset's own labels (its
`meta/elegance_segments.json`, or the runs of positive `next.reward`). The app's Export button (or
`lerobot-jiti-annotate`) turns the segments into a new dataset with the `next.reward` column for training.
"""

from __future__ import annotations

import argparse
import getpass
import ipaddress
import json
import logging
import signal
import sys
import webbrowser
from pathlib import Path

from lerobot_jiti.annotator import curves, presets
from lerobot_jiti.annotator.source import DatasetOpenError, DatasetSource
from lerobot_jiti.annotator.store import AnnotatorBusy, SegmentStore, WriterLock, default_segments_path
from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.data import segments as seg
from lerobot_jiti.data.annotate import SCHEMES
from lerobot_jiti.critic.returns import DEFAULT_DISCOUNT

logger = logging.getLogger(__name__)

PROG = "lerobot-jiti-annotator"


def _dataset_arguments(parser: FlagParser) -> None:
    parser.add_argument("--dataset.repo_id", dest="repo_id", required=True,
                        help="the dataset's repo id (downloaded from the Hub unless --dataset.root is given)")
    parser.add_argument("--dataset.root", dest="root", type=Path, default=None,
                        help="local dataset folder (the one holding meta/info.json); it is never modified")
    parser.add_argument("--segments", type=Path, default=None,
                        help="the segments file to read and write (default: <data home>/annotations/<dataset folder>-"
                        "<hash of its path>.elegance_segments.json, data home = $LEROBOT_JITI_DATA, else "
                        "$XDG_DATA_HOME/lerobot-jiti, else ~/.local/share/lerobot-jiti)")
    parser.add_argument("--preset", choices=presets.PRESET_CHOICES, default="auto",
                        help="task presets (ITC text and criteria shown while labelling): so100_real = the paper's 6 "
                        "real SO-100 tasks, libero_elegant = the LIBERO-Elegant tasks, auto = the one matching the "
                        "dataset's task instructions, none = generic criteria only")
    parser.add_argument("--gamma", type=float, default=DEFAULT_DISCOUNT,
                        help=f"discount of the MC-return curves (default {DEFAULT_DISCOUNT:g}, the critic's "
                        "--policy.discount default); changeable in the viewer")
    parser.add_argument("--reward_scheme", choices=SCHEMES, default="segment",
                        help="segment: 1 inside elegant segments; binary: 1 on the last frame of episodes holding "
                        "one (as lerobot-jiti-annotate and the critic's --policy.reward_scheme)")


#: options a release renamed to LeRobot's flag style
RENAMED = {"--reward-scheme": "--reward_scheme", "--output-dir": "--output_dir"}


def serve_parser() -> FlagParser:
    parser = FlagParser(
        prog=PROG,
        renamed=RENAMED,
        description="Elegance Segment Annotator and Reward Validation Viewer: a local web app to mark elegant / "
        "violation segments on the synchronized camera videos of a LeRobotDataset, and to check the resulting "
        "per-frame rewards and MC returns. Run `lerobot-jiti-annotator plot --help` for the PNG plots.",
        epilog="Keyboard (shown in the app with ?): space play/pause, left/right one frame (shift: 10), I mark in, "
        "O mark out, 1 label elegant, 0 label violation, C next criterion, N/P next/previous episode, U or "
        "ctrl+Z undo, delete remove the selected segment.",
    )
    _dataset_arguments(parser)
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1: only this machine can open the app; anything else "
                        "lets anyone who reaches it edit the labels)")
    parser.add_argument("--port", type=int, default=8765, help="port to listen on (0 picks a free one)")
    parser.add_argument("--labeller", default=getpass.getuser(),
                        help="name recorded as labelled_by=human:<name> on new segments (default: your user name)")
    parser.add_switch("--open", help="open the app in the default web browser")
    return parser


def plot_parser() -> FlagParser:
    parser = FlagParser(
        prog=f"{PROG} plot",
        renamed=RENAMED,
        description="Write reward validation plots as PNG files: per episode, reward per frame with the segments "
        "shaded and MC return; and a dataset summary (episode_<i>.png, summary.png). The segments are those "
        "the annotator would show (its segments file, else the dataset's own labels).",
    )
    _dataset_arguments(parser)
    parser.add_argument("--output_dir", type=Path, required=True, help="folder for the PNG files (created)")
    parser.add_argument("--episodes", default=None,
                        help="comma-separated episode indices to plot (default: all); the summary covers all")
    return parser


def _fail(message: str) -> None:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def initial_segments(source: DatasetSource) -> list[seg.Segment]:
    """What labelling starts from without a segments file: the dataset's own segments, else its reward runs."""
    stored = source.stored_segments()
    if stored is not None:
        return stored
    rewards = source.stored_rewards()
    return seg.segments_from_rewards(rewards, labelled_by="dataset:next.reward") if rewards else []


def _open(args: argparse.Namespace) -> tuple[DatasetSource, Path]:
    try:
        source = DatasetSource(args.repo_id, args.root)
    except (DatasetOpenError, seg.SegmentsError) as err:
        _fail(str(err))
    path = (args.segments or default_segments_path(source.root)).expanduser().resolve()
    if path == source.root or source.root in path.parents:
        _fail(f"--segments={path} is inside the dataset, which the annotator never writes: choose a path outside "
              f"{source.root}")
    return source, path


def _load_store(path: Path, source: DatasetSource, labeller: str) -> SegmentStore:
    try:
        return SegmentStore(path, source.episode_lengths, initial_segments(source), labeller)
    except seg.SegmentsError as err:
        _fail(f"{err}\nThe annotator will not overwrite it: fix the file, pass another --segments, or move it aside "
              "to start from the dataset's own labels.")


def serve(argv: list[str]) -> None:
    args = serve_parser().parse_args(argv)
    source, path = _open(args)
    try:
        lock = WriterLock(path)
    except AnnotatorBusy as err:
        _fail(str(err))
    try:
        store = _load_store(path, source, args.labeller)
        preset = presets.choose_preset(args.preset, [ep.task for ep in source.episodes.values()])
        from lerobot_jiti.annotator.server import AnnotatorApp, make_server

        try:
            app = AnnotatorApp(source, store, preset, args.gamma, args.reward_scheme)
        except ValueError as err:
            _fail(str(err))
        try:
            server = make_server(app, args.host, args.port)
        except OSError as err:
            _fail(f"cannot listen on {args.host}:{args.port} ({err.strerror}): pass another --port (0 = any free)")
        url = f"http://{args.host}:{server.server_port}/"
        lock.describe(url)
        if not _is_loopback(args.host):
            logger.warning("Listening on %s: anyone who can reach this machine can edit the labels", args.host)
        logger.info("Dataset %s (%s): %d episodes, cameras %s", source.repo_id, source.root, len(source.episodes),
                    source.cameras)
        logger.info("Segments file %s (%s, %d segments); preset %s", path,
                    {"file": "loaded", "dataset": "starting from the dataset's labels", "empty": "new"}[store.origin],
                    len(store.segments), preset.name if preset else "none")
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # before "ready": a stop right after must be clean
        print(f"Annotator ready: {url}", flush=True)
        if args.open:
            webbrowser.open(url)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            server.server_close()
    finally:
        lock.release()


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def plot(argv: list[str]) -> None:
    args = plot_parser().parse_args(argv)
    from lerobot_jiti.annotator import plot as plots  # matplotlib: after --help

    source, path = _open(args)
    store = _load_store(path, source, labeller="")
    preset = presets.choose_preset(args.preset, [ep.task for ep in source.episodes.values()])
    try:
        curves.check_settings(args.gamma, args.reward_scheme)
        episodes = ([int(e) for e in args.episodes.split(",") if e.strip()] if args.episodes
                    else sorted(source.episodes))
    except ValueError as err:
        _fail(str(err))
    missing = [e for e in episodes if e not in source.episodes]
    if missing:
        _fail(f"--episodes {missing} are not in the dataset (it has episodes 0..{len(source.episodes) - 1})")
    stored = source.stored_rewards()
    lengths = source.episode_lengths
    written = []
    for episode in episodes:
        ep = source.episodes[episode]
        episode_curves = curves.episode_curves(store.segments, lengths, episode, args.gamma, args.reward_scheme,
                                               stored[episode] if stored else None)
        written.append(plots.plot_episode(
            episode_curves, store.episode_segments(episode), episode=episode, fps=source.fps,
            title=presets.episode_title(preset, ep.task), gamma=args.gamma,
            path=args.output_dir / f"episode_{episode:03d}.png"))
    tasks = {e: presets.episode_title(preset, ep.task) for e, ep in source.episodes.items()}
    summary = curves.dataset_summary(store.segments, lengths, tasks, args.gamma, args.reward_scheme)
    written.append(plots.plot_summary(summary, args.output_dir / "summary.png"))
    print(json.dumps({"segments": str(path) if store.origin == "file" else store.origin,
                      "plots": [str(p) for p in written]}))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if argv[:1] == ["plot"]:
        plot(argv[1:])
    else:
        serve(argv)


if __name__ == "__main__":
    main()
