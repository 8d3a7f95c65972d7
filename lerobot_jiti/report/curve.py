"""`lerobot-jiti-report curve`: a policy's learning curve, SR and ESR per task against training updates.

Each point is one `lerobot-eval` output folder of one checkpoint (`--env.stats_dir` pointing into it, as the
reproduction's stage 2b writes), keyed by the checkpoint's step. Optionally the demonstrator the policy
imitates is put beside it (`--demonstrator`: collected datasets, whose `meta/elegance_episodes.json` holds the
monitor's verdict of every demonstration), so the curve answers the question it is drawn for: is the policy
still improving with more updates, flat below its demonstrator, or competent? Writes JSON, a Markdown table
and a plot (overall SR / ESR against the step, one faint line per task, the demonstrator dashed).
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_jiti.report.compare import _load, rates_by_task

DEMONSTRATOR_EPISODES = "meta/elegance_episodes.json"  # collect.EPISODES_FILE (not imported: that loads LeRobot)


def learning_curve(checkpoints: dict[int, Path], demonstrator: list[Path] | None = None) -> dict:
    """Per checkpoint step (ascending): episodes, SR and ESR (95 % Wilson intervals), overall and per task;
    with `demonstrator` datasets, the same figures over their demonstrations, for the tasks evaluated."""
    if not checkpoints:
        raise ValueError("no checkpoint given: pass --checkpoint STEP=DIR for each evaluated checkpoint")
    points = {step: rates_by_task(_load(Path(folder))[0]) for step, folder in sorted(checkpoints.items())}
    result: dict = {"steps": list(points), "points": {str(step): figures for step, figures in points.items()}}
    if demonstrator:
        evaluated = {t for figures in points.values() for t in figures["tasks"]}
        records = []
        for root in demonstrator:
            path = Path(root) / DEMONSTRATOR_EPISODES
            if not path.is_file():
                raise FileNotFoundError(f"{path} is missing: --demonstrator takes the root of a dataset written by "
                                        "lerobot-jiti-collect")
            records += [r for r in json.loads(path.read_text()) if r["task"] in evaluated]
        if not records:
            raise ValueError(f"the --demonstrator datasets hold none of the evaluated tasks {sorted(evaluated)}")
        result["demonstrator"] = rates_by_task(records)
    return result


def to_markdown(result: dict) -> str:
    """One row per checkpoint (and the demonstrator): overall SR / ESR, then SR / ESR per task."""
    tasks = sorted({t for figures in result["points"].values() for t in figures["tasks"]})
    lines = ["| updates | episodes | SR % [95 % CI] | ESR % [95 % CI] | " + " | ".join(f"{t} SR / ESR" for t in tasks)
             + " |", "|---|---|---|---|" + "---|" * len(tasks)]
    rows = [(f"{int(step):,}".replace(",", " "), result["points"][str(step)]) for step in result["steps"]]
    if "demonstrator" in result:
        rows.append(("demonstrator", result["demonstrator"]))
    for label, figures in rows:
        o = figures["overall"]
        cells = [f"{figures['tasks'][t]['sr']:.0f} / {figures['tasks'][t]['esr']:.0f}" if t in figures["tasks"] else "-"
                 for t in tasks]
        lines.append(f"| {label} | {o['episodes']} | {o['sr']:.1f} [{o['sr_ci95'][0]:.1f}, {o['sr_ci95'][1]:.1f}] | "
                     f"{o['esr']:.1f} [{o['esr_ci95'][0]:.1f}, {o['esr_ci95'][1]:.1f}] | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_curve(result: dict, path: Path) -> Path:
    """SR and ESR (%) against the step: overall with its 95 % band, each task faint, the demonstrator dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = result["steps"]
    figure, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for axis, metric, title in ((axes[0], "sr", "task success (SR)"), (axes[1], "esr", "elegant success (ESR)")):
        points = [result["points"][str(s)] for s in steps]
        tasks = sorted({t for p in points for t in p["tasks"]})
        for task in tasks:
            axis.plot(steps, [p["tasks"].get(task, {}).get(metric, float("nan")) for p in points], lw=0.8,
                      alpha=0.35, label=task)
        overall = [p["overall"][metric] for p in points]
        axis.fill_between(steps, [p["overall"][f"{metric}_ci95"][0] for p in points],
                          [p["overall"][f"{metric}_ci95"][1] for p in points], color="k", alpha=0.1)
        axis.plot(steps, overall, "k-o", lw=2, label="all tasks")
        if "demonstrator" in result:
            axis.axhline(result["demonstrator"]["overall"][metric], color="k", ls="--", lw=1.2, label="demonstrator")
        axis.set_title(title)
        axis.set_xlabel("training updates")
        axis.set_ylim(-2, 102)
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("% of episodes")
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
