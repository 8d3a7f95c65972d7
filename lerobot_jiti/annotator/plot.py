"""PNG plots of the reward validation view, for reports (`lerobot-jiti-annotator plot`).

One figure per episode (reward per frame with the labelled segments shaded, MC return below; the dataset's
stored reward column dashed when it has one) and one summary figure over the dataset (return at the first
frame and rewarded frames per episode).
"""

from __future__ import annotations

from pathlib import Path

from lerobot_jiti.atomic import atomic_write

ELEGANT_COLOUR, VIOLATION_COLOUR, UNLABELLED_COLOUR = "#2e9d5b", "#d0453a", "#9aa0a6"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    _pyplot().close(fig)
    return path


def plot_episode(curves: dict, segments: list[dict], *, episode: int, fps: int, title: str, gamma: float,
                 path: Path) -> Path:
    """Reward and MC-return curves of one episode, segments shaded (elegant green, violations red)."""
    plt = _pyplot()
    frames = range(len(curves["reward"]))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 4.8), sharex=True, constrained_layout=True)
    for axis in (top, bottom):
        for segment in segments:
            colour = ELEGANT_COLOUR if segment["label"] == "elegant" else VIOLATION_COLOUR
            axis.axvspan(segment["start"] - 0.5, segment["end"] - 0.5, color=colour, alpha=0.18, lw=0)
    violations = [s for s in segments if s["label"] == "violation"]
    for i, segment in enumerate(violations):  # staggered, so close violations stay readable
        top.axvline(segment["start"], color=VIOLATION_COLOUR, lw=1)
        right_half = segment["start"] > len(curves["reward"]) / 2
        top.text(segment["start"] + (-1 if right_half else 1), 1.17 - 0.11 * (i % 3),
                 segment.get("criterion") or "violation", color=VIOLATION_COLOUR, fontsize=8, va="center",
                 ha="right" if right_half else "left")
    top.step(frames, curves["reward"], where="mid", color="#1f5fbf", label="reward (segments)")
    bottom.plot(frames, curves["mc_return"], color="#1f5fbf", label=f"MC return (gamma={gamma:g})")
    if "stored_reward" in curves:
        top.step(frames, curves["stored_reward"], where="mid", color="#444", ls="--", lw=1,
                 label="reward (dataset column)")
        bottom.plot(frames, curves["stored_mc_return"], color="#444", ls="--", lw=1, label="MC return (dataset column)")
    top.set_ylim(-0.1, 1.25)
    top.set_yticks([0, 0.5, 1])
    top.set_ylabel("reward")
    bottom.set_ylabel("return")
    bottom.set_xlabel(f"frame ({fps} fps)")
    top.legend(loc="upper left", fontsize=8)
    bottom.legend(loc="upper left", fontsize=8)
    top.set_title(f"episode {episode}: {title}", fontsize=10)
    return _save(fig, path)


def plot_summary(summary: dict, path: Path) -> Path:
    """Return at the first frame and rewarded frames for every episode (grey bars: not labelled yet)."""
    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    rows = summary["episodes"]
    totals = summary["totals"]
    x = [row["episode"] for row in rows]
    colours = [ELEGANT_COLOUR if row["elegant_segments"] else VIOLATION_COLOUR if row["labelled"]
               else UNLABELLED_COLOUR for row in rows]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 4.8), sharex=True, constrained_layout=True)
    top.bar(x, [row["return_at_start"] for row in rows], color=colours)
    top.set_ylabel("return at frame 0")
    bottom.bar(x, [row["rewarded_frames"] for row in rows], color=colours)
    bottom.set_ylabel("rewarded frames")
    bottom.set_xlabel("episode")
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    top.set_title(
        f"{totals['labelled_episodes']}/{totals['episodes']} episodes labelled, {totals['elegant_episodes']} with an "
        f"elegant segment, {totals['rewarded_fraction']:.1%} of frames rewarded "
        f"(gamma={totals['gamma']:g}, {totals['reward_scheme']} rewards)",
        fontsize=9,
    )
    return _save(fig, path)
