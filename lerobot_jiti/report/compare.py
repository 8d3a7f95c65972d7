"""`lerobot-jiti-report compare`: variants evaluated on the same episodes, side by side, with significance.

Each variant is one `lerobot-eval` output folder (with `--env.stats_dir` and, for jiti, `--policy.stats_dir`
pointing into it; a `command.txt` there, as the reproduction's stage 5 writes, is copied into the result). Per variant and task: episodes, SR and ESR with 95 % Wilson intervals, interventions and
decisions per episode, median decision latency (jiti's own per-decision timing); per requested pair (e.g. jiti vs base, jiti vs full): McNemar's exact test on the
paired ESR (and SR) outcomes, overall and per task. `provenance` names the machine and software that
collected the figures (latencies are only comparable on one machine) and each variant's command.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from lerobot_jiti.machine import describe_machine
from lerobot_jiti.report.cli import ENV_EPISODES, JITI_EPISODES, read_jsonl
from lerobot_jiti.report.significance import mcnemar_exact, pair_outcomes, wilson_interval

METRICS = {"sr": "task_success", "esr": "elegant_success"}
COMMAND_FILE = "command.txt"  # the lerobot-eval command line that produced a variant's folder


def _rates(records: list[dict]) -> dict:
    n = len(records)
    figures: dict = {"episodes": n}
    for name, key in METRICS.items():
        successes = sum(bool(r[key]) for r in records)
        low, high = wilson_interval(successes, n)
        figures[name] = round(100.0 * successes / n, 2)
        figures[f"{name}_ci95"] = [round(100.0 * low, 2), round(100.0 * high, 2)]
    return figures


def rates_by_task(records: list[dict]) -> dict:
    """`_rates` over all `records` ("overall") and per task ("tasks", sorted by name)."""
    return {"overall": _rates(records),
            "tasks": {t: _rates([r for r in records if r["task"] == t]) for t in sorted({r["task"] for r in records})}}


def _load(folder: Path) -> tuple[list[dict], list[dict]]:
    records = read_jsonl(folder / ENV_EPISODES)
    if not records:
        raise FileNotFoundError(f"{folder / ENV_EPISODES} is missing or empty: evaluate with "
                                f"--env.stats_dir={folder} (and --policy.stats_dir={folder} for jiti)")
    return records, read_jsonl(folder / JITI_EPISODES)


def compare_runs(variants: dict[str, Path], pairs: list[tuple[str, str]]) -> dict:
    """Per-variant figures and paired tests; see the module docstring."""
    unknown = {name for pair in pairs for name in pair} - set(variants)
    if unknown:
        raise ValueError(f"--pair names {sorted(unknown)} are not among the variants {sorted(variants)}")
    loaded = {name: _load(Path(folder)) for name, folder in variants.items()}
    here = f"{Path.cwd()}/"  # commands are quoted with paths relative to the working directory
    commands = {name: (Path(folder) / COMMAND_FILE).read_text().strip().replace(here, "")
                for name, folder in variants.items() if (Path(folder) / COMMAND_FILE).is_file()}
    result: dict = {"variants": {}, "pairs": [],
                    "provenance": {"collected_on": describe_machine(), "commands": commands}}
    for name, (records, jiti) in loaded.items():
        entry = rates_by_task(records)
        if jiti:
            entry["overall"]["interventions_per_episode"] = round(sum(e["interventions"] for e in jiti) / len(jiti), 3)
            entry["overall"]["decisions_per_episode"] = round(sum(e["decisions"] for e in jiti) / len(jiti), 3)
            times = [t for e in jiti for t in e.get("decision_ms", []) if t == t]  # (t == t: not NaN)
            if times:
                entry["overall"]["decision_ms_median"] = round(statistics.median(times), 3)
        result["variants"][name] = entry
    for first, second in pairs:
        records_a, records_b = loaded[first][0], loaded[second][0]
        comparison: dict = {"first": first, "second": second}
        for name, key in METRICS.items():
            comparison[name] = mcnemar_exact(*pair_outcomes(records_a, records_b, key))
        comparison["tasks"] = {}
        for task in sorted({r["task"] for r in records_a} & {r["task"] for r in records_b}):
            a = [r for r in records_a if r["task"] == task]
            b = [r for r in records_b if r["task"] == task]
            comparison["tasks"][task] = {"esr": mcnemar_exact(*pair_outcomes(a, b, "elegant_success"))}
        interventions = [result["variants"][v]["overall"].get("interventions_per_episode") for v in (first, second)]
        if None not in interventions and interventions[1] > 0:
            comparison["intervention_ratio"] = round(interventions[0] / interventions[1], 4)
        result["pairs"].append(comparison)
    return result


def to_markdown(result: dict) -> str:
    lines = ["| variant | episodes | SR % [95 % CI] | ESR % [95 % CI] | interventions / episode | decision ms (median) |",
             "|---|---|---|---|---|---|"]
    for name, entry in result["variants"].items():
        o = entry["overall"]
        lines.append(f"| {name} | {o['episodes']} | {o['sr']:.1f} [{o['sr_ci95'][0]:.1f}, {o['sr_ci95'][1]:.1f}] | "
                     f"{o['esr']:.1f} [{o['esr_ci95'][0]:.1f}, {o['esr_ci95'][1]:.1f}] | "
                     f"{o.get('interventions_per_episode', '-')} | {o.get('decision_ms_median', '-')} |")
    names = list(result["variants"])
    tasks = sorted({t for entry in result["variants"].values() for t in entry["tasks"]})
    lines += ["", "| task | " + " | ".join(f"{n} SR / ESR %" for n in names) + " |", "|---|" + "---|" * len(names)]
    for task in tasks:
        cells = []
        for name in names:
            figures = result["variants"][name]["tasks"].get(task)
            cells.append("-" if figures is None else f"{figures['sr']:.0f} / {figures['esr']:.0f} (n={figures['episodes']})")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    if result["pairs"]:
        lines += ["", "| pair | paired episodes | ESR: first only / second only | McNemar p (ESR) | McNemar p (SR) "
                  "| intervention ratio |", "|---|---|---|---|---|---|"]
        for pair in result["pairs"]:
            esr = pair["esr"]
            lines.append(f"| {pair['first']} vs {pair['second']} | {esr['pairs']} | {esr['first_only']} / "
                         f"{esr['second_only']} | "
                         f"{esr['p_value']:.4g} | {pair['sr']['p_value']:.4g} | {pair.get('intervention_ratio', '-')} |")
    machine = result.get("provenance", {}).get("collected_on")
    if machine:
        lines += ["", f"Collected on {machine['machine']} ({machine['cpu_cores']} cores), torch {machine['torch']}, "
                  f"lerobot {machine['lerobot']}, mujoco {machine['mujoco']} (hf-libero {machine['hf_libero']}), "
                  f"lerobot_policy_jiti {machine['lerobot_policy_jiti']} "
                  f"(commit {machine['git_commit']})."]
    return "\n".join(lines) + "\n"
