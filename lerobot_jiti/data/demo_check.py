"""`lerobot-jiti-demo-check`: does the scripted demonstrator show what each style claims, on LIBERO's init states?

For every task x style x init state it runs one noise-free scripted episode (state observation) and records the
monitor's verdict. The table it prints is the one in docs/demonstrator.md:

- elegant style: the share of episodes that are task-successful, and judged elegant (targets >= 95 % / >= 90 %);
- each violation style: the share that flag the criterion the style breaks (target >= 90 %), and the share that
  flag no other criterion (target >= 80 %);
- collection speed: episodes per minute (wall clock, reset included) on this machine.

One JSON line per episode is appended to `--log` as it finishes, so a stopped run resumes where it stopped
(episodes already logged are skipped) and the table can be printed from the log alone (`--table_only`).
"""

from __future__ import annotations

import json
import logging
import time
from collections import defaultdict
from pathlib import Path

from tqdm import tqdm

from lerobot_jiti.cli_parser import FlagParser

#: The criterion each violation style breaks (what its episodes must flag).
STYLE_CRITERION = {
    "premature_release": "task_sequence",
    "off_centre": "target_pose",
    "misaligned": "pose_alignment",
    "collision": "collision_free",
}
TARGETS = {"task_success": 0.95, "elegant": 0.90, "own": 0.90, "only_own": 0.80}


def run_check(task_name: str, style: str, init_state: int, env=None) -> dict:
    """One noise-free scripted episode; its verdict as a log record."""
    import numpy as np

    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv
    from lerobot_jiti.envs.libero_elegant.scripted import ScriptedDemonstrator

    own_env = env is None
    env = LiberoElegantEnv(task_name, obs_type="state") if own_env else env
    start = time.perf_counter()
    try:
        env.init_state_id = init_state
        env.reset()
        script = ScriptedDemonstrator(env, style, noise=0.0, rng=np.random.default_rng(init_state))
        while True:
            _, _, terminated, truncated, info = env.step(script.act())
            if terminated or truncated:
                break
    finally:
        if own_env:
            env.close()
    flagged = sorted({v["criterion"] for v in info["violations"]})
    return {"task": task_name, "style": style, "init_state": init_state, "task_success": bool(info["task_success"]),
            "elegant_success": bool(info["elegant_success"]), "flagged": flagged, "steps": env._steps,
            "seconds": round(time.perf_counter() - start, 2)}


def load_log(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def summarise(records: list[dict]) -> dict[str, dict[str, dict]]:
    """task -> style -> {episodes, task_success, elegant, own, only_own (shares), episodes_per_minute}."""
    grouped: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for record in records:
        grouped[(record["task"], record["style"])].append(record)
    table: dict[str, dict[str, dict]] = defaultdict(dict)
    for (task, style), rows in sorted(grouped.items()):
        n = len(rows)
        row = {"episodes": n, "task_success": sum(r["task_success"] for r in rows) / n,
               "elegant": sum(r["elegant_success"] for r in rows) / n,
               "episodes_per_minute": 60.0 * n / sum(r["seconds"] for r in rows)}
        criterion = STYLE_CRITERION.get(style)
        if criterion is not None:
            row["own"] = sum(criterion in r["flagged"] for r in rows) / n
            row["only_own"] = sum(set(r["flagged"]) <= {criterion} for r in rows) / n
        table[task][style] = row
    return table


def markdown_table(records: list[dict]) -> str:
    """docs/demonstrator.md's table: one row per task and style, with the targets each share must reach."""
    lines = [
        "| task | style | episodes | task success | judged elegant | flags its criterion | flags no other | "
        "episodes / min |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def share(value: float, target: str) -> str:
        return f"{value:.0%}" + ("" if value >= TARGETS[target] else " (below target)")

    for task, styles in summarise(records).items():
        speed = sum(r["episodes"] for r in styles.values()) / sum(r["episodes"] / r["episodes_per_minute"]
                                                                   for r in styles.values())
        for style, row in styles.items():
            if style == "elegant":
                cells = [share(row["task_success"], "task_success"), share(row["elegant"], "elegant"), "", ""]
            else:
                cells = [f"{row['task_success']:.0%}", f"{row['elegant']:.0%}",
                         share(row["own"], "own") if "own" in row else "", share(row["only_own"], "only_own")
                         if "only_own" in row else ""]
            lines.append(f"| {task} | {style} | {row['episodes']} | " + " | ".join(cells) + f" | {speed:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    from lerobot_jiti.data.collect import COLLECTABLE_TASKS
    from lerobot_jiti.envs.libero_elegant.scripted import styles_for
    from lerobot_jiti.envs.libero_elegant.tasks import get_task

    parser = FlagParser(
        prog="lerobot-jiti-demo-check",
        description="Run the scripted demonstrator over LIBERO's init states for each task and style and print "
        "how often each style shows what it claims (docs/demonstrator.md's table). Resumable through --log.",
    )
    parser.add_argument("--log", type=Path, required=True, help="JSON-lines file of finished episodes (appended)")
    parser.add_argument("--tasks", default=",".join(COLLECTABLE_TASKS),
                        help="comma-separated tasks (default: every collectable task)")
    parser.add_argument("--styles", default=None,
                        help="comma-separated styles (default: every style each task can show)")
    parser.add_argument("--init_states", type=int, default=50, help="LIBERO init states 0..N-1 per task (default 50)")
    parser.add_switch("--table_only", help="print the table from --log without running")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    if not 1 <= args.init_states <= 50:
        parser.error("--init_states must be within 1..50 (LIBERO ships 50 init states per task)")
    if not args.table_only:
        try:
            tasks = [get_task(name) for name in args.tasks.split(",") if name]
        except ValueError as err:
            parser.error(str(err))
        wanted = None if args.styles is None else set(args.styles.split(","))
        if wanted is not None and wanted - set(STYLE_CRITERION) - {"elegant"}:
            parser.error(f"unknown style(s) {sorted(wanted - set(STYLE_CRITERION) - {'elegant'})}; valid: elegant, "
                         f"{', '.join(STYLE_CRITERION)}")
        done = {(r["task"], r["style"], r["init_state"]) for r in load_log(args.log)}
        plan = [(task.name, style, i) for task in tasks for style in styles_for(task)
                if wanted is None or style in wanted for i in range(args.init_states)]
        todo = [key for key in plan if key not in done]
        args.log.parent.mkdir(parents=True, exist_ok=True)
        _run_plan(todo, args.log, total=len(plan))
    print(markdown_table(load_log(args.log)), end="")


def _run_plan(todo: list[tuple[str, str, int]], log: Path, total: int) -> None:
    """Run the episodes still to do, one env per task, appending each record to `log` as it finishes."""
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    env, env_task = None, None
    progress = tqdm(total=total, initial=total - len(todo), desc="lerobot-jiti-demo-check", unit="episode")
    try:
        for task_name, style, init_state in todo:
            if env_task != task_name:
                if env is not None:
                    env.close()
                env, env_task = LiberoElegantEnv(task_name, obs_type="state"), task_name
            record = run_check(task_name, style, init_state, env)
            with open(log, "a") as f:
                f.write(json.dumps(record) + "\n")
            progress.update(1)
            progress.set_postfix(task=task_name, style=style, ok=record["elegant_success"])
    finally:
        if env is not None:
            env.close()
        progress.close()


if __name__ == "__main__":
    main()
