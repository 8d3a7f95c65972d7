"""Per-episode JITI statistics: collected at every reset, written as JSON lines, summarised when the policy is
released.

One batch of episodes (one lerobot-eval rollout of `eval.batch_size` envs) runs between two resets; each batch
row is one episode. Where the lines go: `--policy.stats_dir` when set; otherwise, inside `lerobot-eval`, its
output folder (beside `eval_info.json`, whatever the env), so `lerobot-jiti-report` reads any env's run;
elsewhere (a rollout, a script) nowhere but `policy.episode_statistics`. When the policy is released (at the
end of lerobot-eval, or of a script, at the latest at exit) one summary line is logged (episodes, interventions
per episode, intervention rate, decision latency) and, where the lines went, `jiti_summary.json` is written.
"""

from __future__ import annotations

import json
import logging
import math
import statistics
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from lerobot_jiti.atomic import atomic_write_text

if TYPE_CHECKING:  # not imported at run time: lerobot-jiti-report reads `summarize` without torch
    from lerobot_jiti.intervention import InterventionController

logger = logging.getLogger(__name__)

STATS_FILE = "jiti_episodes.jsonl"
SUMMARY_FILE = "jiti_summary.json"
EVAL_INFO_FILE = "eval_info.json"  # what lerobot-eval writes into its output folder at the end
LEROBOT_EVAL_DEFAULT_OUTPUT = Path("outputs/eval")  # lerobot-eval's folder without --output_dir: <date>/<time>_<job>


def running_lerobot_eval(argv: list[str]) -> bool:
    """True inside `lerobot-eval` (the installed script, `python -m lerobot.scripts.lerobot_eval`, or its main()
    called with sys.argv[0] set to the module's name, as the tests do)."""
    program = Path(argv[0]).name if argv else ""
    return program in ("lerobot-eval", "lerobot_eval.py") or program.endswith("lerobot_eval")


def lerobot_eval_output_dir(argv: list[str]) -> Path | None:
    """The `--output_dir` given to lerobot-eval on its command line (read by LeRobot's own parser helper), or None
    when it was not given."""
    from lerobot.configs.parser import parse_arg

    value = parse_arg("output_dir", argv[1:])
    return Path(value) if value else None


def summarize(episodes: list[dict]) -> dict:
    """Interventions per episode, intervention rate, critic failures and decision latency of `episodes` (rows of
    `jiti_episodes.jsonl`); latency over the timed decisions only (NaN-free), in ms per batched decision."""
    decisions = sum(e["decisions"] for e in episodes)
    interventions = sum(e["interventions"] for e in episodes)
    times = [t for e in episodes for t in e.get("decision_ms", []) if math.isfinite(t)]
    return {
        "episodes": len(episodes),
        "decisions": decisions,
        "interventions": interventions,
        "interventions_per_episode": round(interventions / len(episodes), 4) if episodes else 0.0,
        "intervention_rate": round(interventions / decisions, 4) if decisions else 0.0,
        "critic_failures": sum(e.get("critic_failures", 0) for e in episodes),
        "decision_ms_median": round(statistics.median(times), 3) if times else None,
        "decision_ms_p90": round(statistics.quantiles(times, n=10)[-1], 3) if len(times) >= 2 else None,
    }


class EpisodeLog:
    """Collects per-episode statistics at every reset, appends them to `<folder>/jiti_episodes.jsonl` and writes
    the run's summary when released.

    Args:
        stats_dir: `--policy.stats_dir`; None lets a lerobot-eval run write into its output folder.
        argv: the command line of this process (sys.argv), to recognise lerobot-eval and its `--output_dir`.
    """

    def __init__(self, stats_dir: str | None, argv: list[str] | None = None):
        argv = sys.argv if argv is None else argv
        self._in_lerobot_eval = running_lerobot_eval(argv)
        self.stats_dir = Path(stats_dir) if stats_dir else None
        if self.stats_dir is None and self._in_lerobot_eval:
            self.stats_dir = lerobot_eval_output_dir(argv)  # None: LeRobot's dated folder, found at release
        self.finished: list[dict] = []
        self.batch_index = 0
        self._written = 0  # finished rows already appended to the file
        self._started = time.time()

    def rows(self, controller: InterventionController) -> list[dict]:
        return [
            {"episode_batch": self.batch_index, "row": row, **stats.to_dict()}
            for row, stats in enumerate(controller.episodes)
        ]

    def close_batch(self, controller: InterventionController) -> None:
        """Store (and write) the controller's episodes, if any, then reset it for the next batch."""
        rows = self.rows(controller)
        controller.reset()
        if not rows:
            return
        self.batch_index += 1
        self.finished.extend(rows)
        if self.stats_dir is not None:
            self._append(self.stats_dir)

    def release(self, controller: InterventionController) -> None:
        """The end of the run: the open batch closed, the summary logged and written beside the lines."""
        self.close_batch(controller)
        if not self.finished:
            return
        summary = summarize(self.finished)
        latency = summary["decision_ms_median"]
        logger.info(
            "jiti: %d episodes, %.2f interventions per episode (%.1f %% of %d decisions), decision %s ms median%s",
            summary["episodes"], summary["interventions_per_episode"], 100 * summary["intervention_rate"],
            summary["decisions"], "-" if latency is None else f"{latency:.1f}",
            f", {summary['critic_failures']} critic failures" if summary["critic_failures"] else "",
        )
        folder = self.stats_dir or (self._default_eval_folder() if self._in_lerobot_eval else None)
        if folder is None:
            return
        self._append(folder)
        atomic_write_text(folder / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")

    def _append(self, folder: Path) -> None:
        """Append the finished rows not written yet to `folder/jiti_episodes.jsonl`."""
        pending = self.finished[self._written:]
        if not pending:
            return
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / STATS_FILE, "a") as f:
            for row in pending:
                f.write(json.dumps(row) + "\n")
        self._written = len(self.finished)

    def _default_eval_folder(self) -> Path | None:
        """lerobot-eval's own dated output folder (no --output_dir given): the newest one whose eval_info.json
        was written since this policy was built."""
        written = [p for p in LEROBOT_EVAL_DEFAULT_OUTPUT.glob(f"*/*/{EVAL_INFO_FILE}")
                   if p.stat().st_mtime >= self._started]
        return max(written, key=lambda p: p.stat().st_mtime).parent if written else None
