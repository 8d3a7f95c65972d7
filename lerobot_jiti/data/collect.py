"""`lerobot-jiti-collect`: mixed-quality scripted demonstrations on LIBERO-Elegant, annotated automatically.

Per episode a quality style is drawn (half `elegant`, the rest split over the flawed styles of
`envs/libero_elegant/scripted.py` the task can show, plus `jittery`: heavy action noise; `--styles` restricts
the draw) and a small action noise (standard deviation drawn from U(0, `--noise_max`), each draw held for
`--noise_hold` steps); the scripted
demonstrator runs in the `libero_elegant` env, whose monitors give the verdict. The small noise is executed but
not recorded: each frame's action is the demonstrator's clean action from the state the noise led to
(DART-style corrective demonstrations; `jittery` records its noise, which is its flaw). Output: a LeRobotDataset v3 with
LeRobot's LIBERO features (8-D `observation.state`, 7-D `action`, task strings, 20 fps; two cameras
`observation.images.image/image2` with `--cameras`, else the 51-D `observation.environment_state`), and:

- `next.reward`: 1 on a 25-frame window around the release of each elegant episode, 0 elsewhere;
- `meta/elegance_segments.json`: those windows, plus one `violation` segment per violation (the source of
  truth; `lerobot-jiti-annotate` regenerates `next.reward` from it);
- `meta/elegance_episodes.json`: per episode the drawn style, noise, init state and the monitor's verdict;
- `meta/elegance_collection.json`: the settings the episodes were drawn with (seed, noise, styles, cameras),
  which a resumed run must repeat (written when the dataset is created).

Seeded (episode e uses seed + e), resumable (re-running with the same output continues after the last saved
episode), with a progress bar.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.atomic import atomic_write_text
from lerobot_jiti.data import segments as seg
from lerobot_jiti.envs.libero_elegant.setup import LiberoSetupError
from lerobot_jiti.envs.libero_elegant.tasks import ElegantTask

logger = logging.getLogger(__name__)

EPISODES_FILE = "meta/elegance_episodes.json"
SETTINGS_FILE = "meta/elegance_collection.json"
RECORDS_EXECUTED_ACTION = ("jittery",)  # styles whose frames record the noisy executed action (`recorded_action`)
STYLE_WEIGHTS = {
    "elegant": 0.5,
    "premature_release": 0.1,
    "off_centre": 0.1,
    "misaligned": 0.1,
    "collision": 0.1,
    "jittery": 0.1,
}
JITTERY_NOISE = 0.35
#: Corrective (DART) noise: an episode's translation-noise standard deviation is drawn from U(0, NOISE_MAX), in
#: action units (1 = a full OSC step); each draw is held for NOISE_HOLD steps. These defaults are the published
#: datasets': small, independent per step.
NOISE_MAX = 0.03
NOISE_HOLD = 1
WINDOW_FRAMES = 25
FPS = 20
#: Tasks the scripted demonstrator is verified on (docs/demonstrator.md: how often each
#: style shows what it claims, per task).
COLLECTABLE_TASKS = ("T-0", "T-1", "T-2", "T-3", "T-4", "T-5", "T-6", "T-7", "G-milk", "G-alphabet_soup",
                     "G-salad_dressing", "G-bbq_sauce", "G-tomato_sauce", "G-orange_juice")


def dataset_features(cameras: bool, image_size: int) -> dict:
    from lerobot_jiti.envs.libero_elegant.tasks import ENV_STATE_DIM, STATE_DIM

    features: dict = {
        "observation.state": {"dtype": "float32", "shape": (STATE_DIM,), "names": None},
        "action": {"dtype": "float32", "shape": (7,), "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    }
    if cameras:
        for name in ("image", "image2"):
            features[f"observation.images.{name}"] = {
                "dtype": "video",
                "shape": (image_size, image_size, 3),
                "names": ["height", "width", "channel"],
            }
    else:
        features["observation.environment_state"] = {"dtype": "float32", "shape": (ENV_STATE_DIM,), "names": None}
    return features


def collectable_styles(task: ElegantTask) -> tuple[str, ...]:
    """The styles `lerobot-jiti-collect` can draw on `task`: the demonstrator's, plus `jittery`."""
    from lerobot_jiti.envs.libero_elegant.scripted import styles_for

    return (*styles_for(task), "jittery")


def draw_style(rng: np.random.Generator, task: ElegantTask, allowed: tuple[str, ...] | None = None,
               noise_max: float = NOISE_MAX) -> tuple[str, float]:
    """A quality style (among those collectable on `task`, restricted to `allowed` if given) and the action noise
    of one episode (`jittery`'s own, else drawn from U(0, `noise_max`)). The mixed-quality weights of
    `STYLE_WEIGHTS` are renormalised over what is left."""
    shown = [style for style in collectable_styles(task) if allowed is None or style in allowed]
    if not shown:
        raise ValueError(f"none of the styles {', '.join(allowed or ())} can be shown on {task.name}; "
                         f"its styles: {', '.join(collectable_styles(task))}")
    styles, weights = zip(*((style, weight) for style, weight in STYLE_WEIGHTS.items() if style in shown), strict=True)
    style = str(rng.choice(styles, p=np.array(weights) / sum(weights)))
    noise = JITTERY_NOISE if style == "jittery" else float(rng.uniform(0.0, noise_max))
    return style, noise


def elegant_window(release_step: int | None, length: int) -> tuple[int, int]:
    """`WINDOW_FRAMES` frames centred on the release (the key moment), inside the episode."""
    centre = length - 1 if release_step is None else min(release_step, length - 1)
    start = max(0, min(centre - WINDOW_FRAMES // 2, length - WINDOW_FRAMES))
    return start, min(length, start + WINDOW_FRAMES)


def _frame(observation: dict, action: np.ndarray, cameras: bool) -> dict:
    """One dataset frame in LeRobot's LIBERO layout from an env observation."""
    if cameras:
        from lerobot_jiti.envs.libero_elegant.env import robot_state_vector

        robot = observation["robot_state"]
        state = robot_state_vector(robot["eef"]["pos"], robot["eef"]["quat"], robot["gripper"]["qpos"])
        frame = {
            # LeRobot's LIBERO datasets store the images rotated by 180 degrees (its processor flips them back)
            "observation.images.image": observation["pixels"]["image"][::-1, ::-1].copy(),
            "observation.images.image2": observation["pixels"]["image2"][::-1, ::-1].copy(),
        }
    else:
        state = observation["agent_pos"]
        frame = {"observation.environment_state": observation["environment_state"].astype(np.float32)}
    frame["observation.state"] = np.asarray(state, dtype=np.float32)
    frame["action"] = action.astype(np.float32)
    return frame


def recorded_action(style: str, executed: np.ndarray, clean: np.ndarray) -> np.ndarray:
    """The action a frame records. DART-style corrective demonstrations (Laskey et al. 2017,
    arXiv:1703.09327): the executed action carries the small exploration noise, which takes the episode into
    states a noise-free demonstrator never visits; the frame records the demonstrator's clean action from there,
    so a policy imitating the data learns to correct a drift instead of reproducing the noise. The `jittery`
    style records what was executed: its noise is the flaw the data is meant to show."""
    return executed if style in RECORDS_EXECUTED_ACTION else clean


def run_episode(env, style: str, noise: float, rng: np.random.Generator, cameras: bool,
                noise_hold: int = NOISE_HOLD) -> tuple[list[dict], dict]:
    """Frames and the monitor's verdict of one scripted episode. `jittery`'s noise is drawn afresh every step
    (jitter is its flaw); the others' is held `noise_hold` steps."""
    from lerobot_jiti.envs.libero_elegant.scripted import ScriptedDemonstrator

    observation, _ = env.reset()
    jittery = style == "jittery"
    script = ScriptedDemonstrator(env, "elegant" if jittery else style, noise=noise, rng=rng,
                                  noise_hold=1 if jittery else noise_hold)
    frames, info = [], {}
    while True:
        action = script.act()
        frames.append(_frame(observation, recorded_action(style, action, script.clean_action), cameras))
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    verdict = {
        "task_success": bool(info["task_success"]),
        "elegant_success": bool(info["elegant_success"]),
        "criteria": {k.removeprefix("itc_"): bool(v) for k, v in info.items() if k.startswith("itc_")},
        "violations": info["violations"],
        "release_step": env.monitor.release_step,
    }
    return frames, verdict


def collect(
    output_root: Path,
    repo_id: str,
    tasks: list[str],
    episodes_per_task: int,
    seed: int = 0,
    cameras: bool = False,
    image_size: int = 128,
    styles: tuple[str, ...] | None = None,
    noise_max: float = NOISE_MAX,
    noise_hold: int = NOISE_HOLD,
) -> Path:
    """Collect (or continue collecting) the dataset; returns its root. `styles` restricts the styles drawn
    (None: the mixed-quality distribution of `STYLE_WEIGHTS`); `noise_max` / `noise_hold` set the corrective
    noise (module docstring). A resumed dataset must be continued with the settings it was started with."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    unknown = [t for t in tasks if t not in COLLECTABLE_TASKS]
    if unknown:
        raise ValueError(f"the scripted demonstrator cannot do {unknown}; collectable tasks: {', '.join(COLLECTABLE_TASKS)}")
    if styles is not None:
        known = set(STYLE_WEIGHTS)
        if set(styles) - known:
            raise ValueError(f"unknown style(s) {sorted(set(styles) - known)}; valid --styles: {', '.join(STYLE_WEIGHTS)}")
        from lerobot_jiti.envs.libero_elegant.tasks import TASKS

        for name in tasks:
            if not set(styles) & set(collectable_styles(TASKS[name])):
                raise ValueError(f"none of --styles {','.join(styles)} can be shown on {name}; its styles: "
                                 f"{', '.join(collectable_styles(TASKS[name]))}")
    if not 0.0 <= noise_max <= 1.0:
        raise ValueError(f"--noise_max must be within [0, 1] action units (got {noise_max})")
    if noise_hold < 1:
        raise ValueError(f"--noise_hold must be >= 1 step (got {noise_hold})")
    output_root = Path(output_root)
    settings = {"seed": seed, "cameras": cameras, "image_size": image_size,
                "styles": None if styles is None else list(styles), "noise_max": noise_max, "noise_hold": noise_hold}
    _check_resumed_settings(output_root, settings)
    if (output_root / "meta" / "info.json").is_file():
        dataset = LeRobotDataset.resume(repo_id, root=output_root)
        records = json.loads((output_root / EPISODES_FILE).read_text()) if (output_root / EPISODES_FILE).is_file() else []
        segments = seg.load(output_root / seg.SEGMENTS_FILE) if (output_root / seg.SEGMENTS_FILE).is_file() else []
        logger.info("Resuming %s after %d episodes", output_root, dataset.meta.total_episodes)
    else:
        dataset = LeRobotDataset.create(
            repo_id, fps=FPS, features=dataset_features(cameras, image_size), root=output_root,
            robot_type="panda", use_videos=cameras,
        )
        records, segments = [], []
        atomic_write_text(output_root / SETTINGS_FILE, json.dumps(settings, indent=2) + "\n")
    done = dataset.meta.total_episodes
    plan = [(task, k) for task in tasks for k in range(episodes_per_task)]
    collected = [record["task"] for record in records]
    if collected != [task for task, _ in plan[:len(collected)]]:
        raise ValueError(f"{output_root} holds episodes of {', '.join(dict.fromkeys(collected))} in an order this "
                         f"--tasks / --episodes_per_task plan does not start with: resume with the tasks and episodes "
                         "per task it was started with (more episodes per task extend a single-task dataset only), "
                         "or pass a new --dataset.root")
    progress = tqdm(plan, desc="lerobot-jiti-collect", unit="episode", initial=min(done, len(plan)))
    envs: dict[str, LiberoElegantEnv] = {}
    try:
        for episode_index, (task_name, k) in enumerate(plan):
            if episode_index < done:
                continue
            if task_name not in envs:  # one simulation per task, reset per episode
                envs[task_name] = LiberoElegantEnv(
                    task_name, obs_type="pixels_agent_pos" if cameras else "state",
                    observation_height=image_size, observation_width=image_size,
                )
            _record_episode(dataset, envs[task_name], task_name, episode_index, k % 50, seed, cameras, records, segments,
                            styles, noise_max, noise_hold)
            atomic_write_text(output_root / EPISODES_FILE, json.dumps(records, indent=2) + "\n")
            seg.dump(segments, output_root / seg.SEGMENTS_FILE)
            progress.update(1)
            progress.set_postfix(task=task_name, style=records[-1]["style"], elegant=records[-1]["elegant_success"])
    finally:
        for env in envs.values():
            env.close()
        progress.close()
    dataset.finalize()
    return output_root


def _check_resumed_settings(output_root: Path, settings: dict) -> None:
    """Refuse to continue a dataset with settings other than those its episodes were drawn with: the new episodes
    would silently be drawn otherwise (episode e's style and noise come from them)."""
    path = output_root / SETTINGS_FILE
    if not path.is_file():
        return
    started = json.loads(path.read_text())
    changed = {key: (started[key], value) for key, value in settings.items() if key in started and started[key] != value}
    if changed:
        listed = "; ".join(f"{key}: started with {was!r}, now {now!r}" for key, (was, now) in changed.items())
        raise ValueError(f"{output_root} was started with other collection settings ({listed}): re-run with the "
                         "settings of its meta/elegance_collection.json to resume it, or pass a new --dataset.root")


def _record_episode(
    dataset, env, task_name: str, episode_index: int, init_state: int, seed: int, cameras: bool,
    records: list[dict], segments: list[seg.Segment], styles: tuple[str, ...] | None = None,
    noise_max: float = NOISE_MAX, noise_hold: int = NOISE_HOLD,
) -> None:
    """Run one seeded episode, add its frames (with rewards) to the dataset and its record/segments."""
    from lerobot_jiti.envs.libero_elegant.tasks import TASKS

    rng = np.random.default_rng(seed + episode_index)
    style, noise = draw_style(rng, TASKS[task_name], styles, noise_max)
    env.init_state_id = init_state
    frames, verdict = run_episode(env, style, noise, rng, cameras, noise_hold)
    rewards = np.zeros(len(frames), dtype=np.float32)
    if verdict["elegant_success"]:
        start, end = elegant_window(verdict["release_step"], len(frames))
        rewards[start:end] = 1.0
        segments.append(seg.Segment(episode_index, start, end, "elegant", "placement", "monitor:libero_elegant"))
    for violation in verdict["violations"]:
        step = min(max(violation["step"] - 1, 0), len(frames) - 1)
        segments.append(seg.Segment(episode_index, step, step + 1, "violation", violation["criterion"],
                                    "monitor:libero_elegant", violation["check"]))
    for frame, reward in zip(frames, rewards, strict=True):
        dataset.add_frame({**frame, "next.reward": np.array([reward], dtype=np.float32),
                           "task": TASKS[task_name].instruction})
    dataset.save_episode()
    records.append({"episode": episode_index, "task": task_name, "style": style, "noise": round(noise, 4),
                    "noise_hold": 1 if style == "jittery" else noise_hold,
                    "recorded_action": "executed" if style in RECORDS_EXECUTED_ACTION else "clean",
                    "init_state": init_state, "seed": seed + episode_index, "length": len(frames), **verdict})



def main(argv: list[str] | None = None) -> None:
    parser = FlagParser(
        prog="lerobot-jiti-collect",
        renamed={"--output-root": "--dataset.root", "--repo-id": "--dataset.repo_id"},
        description="Collect mixed-quality scripted demonstrations on LIBERO-Elegant as an annotated "
        "LeRobotDataset (next.reward from automatic elegance segments). Re-run to resume.",
    )
    parser.add_argument("--dataset.root", dest="root", type=Path, required=True,
                        help="dataset folder (created, or resumed when it exists)")
    parser.add_argument("--dataset.repo_id", dest="repo_id", default="local/libero_elegant_mixed",
                        help="dataset repo id (default %(default)s)")
    parser.add_argument("--tasks", default="T-0", help=f"comma-separated tasks among {', '.join(COLLECTABLE_TASKS)}")
    parser.add_argument("--episodes_per_task", type=int, default=10, help="episodes per task (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="base seed; episode e uses seed + e")
    parser.add_switch("--cameras", help="record the two cameras (slow on CPU) "
                        "instead of the object poses")
    parser.add_argument("--image_size", type=int, default=128, help="camera image side with --cameras")
    parser.add_argument("--styles", default=None,
                        help=f"comma-separated quality styles to draw from, among {', '.join(STYLE_WEIGHTS)} (each "
                        "task draws those it can show, weights renormalised); default: the mixed-quality "
                        "distribution (half elegant)")
    parser.add_argument("--noise_max", type=float, default=NOISE_MAX,
                        help="corrective (DART) noise: each episode's translation-noise standard deviation is drawn "
                        "from U(0, this), in action units (1 = a full OSC step); executed, not recorded "
                        "(default %(default)s)")
    parser.add_argument("--noise_hold", type=int, default=NOISE_HOLD,
                        help="steps each corrective noise draw is held: 1 = independent per step; the base's chunk "
                        "length gives a drift like a learned policy's (default %(default)s)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    if args.episodes_per_task < 1:
        parser.error("--episodes_per_task must be >= 1")
    try:
        styles = None if args.styles is None else tuple(style for style in args.styles.split(",") if style)
        root = collect(args.root, args.repo_id, [t for t in args.tasks.split(",") if t],
                       args.episodes_per_task, args.seed, args.cameras, args.image_size, styles, args.noise_max,
                       args.noise_hold)
    except (ValueError, LiberoSetupError) as err:  # bad task names; LIBERO not installed or misconfigured
        parser.error(str(err))
    from lerobot_jiti.data.stats import dataset_table

    print(dataset_table(root))


if __name__ == "__main__":
    main()
