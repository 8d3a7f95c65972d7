"""`lerobot-jiti-report card`: a checkpoint's model card written again with a `compare` result's figures."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

from lerobot_jiti.report.compare import to_markdown as comparison_markdown

REPORT = str(Path(sys.executable).with_name("lerobot-jiti-report"))
REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "examples" / "checkpoints" / "jiti_libero_elegant"
SHIPPED_RESULTS = REPO / "examples" / "reproduce" / "results_base60k.json"  # the run whose checkpoint is shipped


def _digests(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != "README.md"}


def _card(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([REPORT, "card", *args], capture_output=True, text=True, timeout=300)


def test_card_states_the_checkpoint_settings_and_the_comparison(tmp_path):
    checkpoint = tmp_path / "jiti"
    shutil.copytree(SHIPPED, checkpoint)
    (checkpoint / "README.md").write_text("stale card\n")
    config = json.loads((checkpoint / "config.json").read_text())
    config["threshold"], config["history_window"] = 0.75, 3  # what a new calibration would write
    (checkpoint / "config.json").write_text(json.dumps(config, indent=4))
    before = _digests(checkpoint)
    shipped_variants = json.loads(SHIPPED_RESULTS.read_text())["variants"]
    comparison = {"variants": {name: shipped_variants[name] for name in ("base", "jiti")}, "pairs": []}
    results = tmp_path / "compare.json"
    results.write_text(json.dumps(comparison))

    written = _card(f"--policy.path={checkpoint}", f"--results={results}")
    assert written.returncode == 0, written.stderr
    card = (checkpoint / "README.md").read_text()
    assert "stale card" not in card and card.startswith("---\n")  # YAML metadata, then the card
    assert "history window k = 3" in card and "threshold tau = 0.75" in card
    assert "embedded base policy (`base_policy/` of this repo)" in card
    for line in comparison_markdown(comparison).splitlines():  # every row of the comparison, as compare prints it
        assert line in card
    assert "Not evaluated yet" not in card
    assert _digests(checkpoint) == before  # only the README changed

    without = _card(f"--policy.path={checkpoint}")  # no results: the card says so
    assert without.returncode == 0, without.stderr
    assert "Not evaluated yet" in (checkpoint / "README.md").read_text()


def test_card_refuses_bad_input_in_one_line(tmp_path):
    not_json = tmp_path / "notes.txt"
    not_json.write_text("SR 70 %")
    no_variants = tmp_path / "eval_info.json"
    no_variants.write_text(json.dumps({"overall": {"pc_success": 70.0}}))
    a_list = tmp_path / "episodes.json"
    a_list.write_text(json.dumps([{"task": "T-0", "elegant_success": True}]))
    cases = [
        ([f"--policy.path={tmp_path}"], "has no config.json"),
        ([f"--policy.path={SHIPPED / 'base_policy'}"], "'diffusion' policy, not a jiti checkpoint"),
        ([f"--policy.path={SHIPPED}", f"--results={not_json}"], "is not a readable JSON file"),
        ([f"--policy.path={SHIPPED}", f"--results={tmp_path / 'missing.json'}"], "is not a readable JSON file"),
        ([f"--policy.path={SHIPPED}", f"--results={no_variants}"], "not a `lerobot-jiti-report compare` result"),
        ([f"--policy.path={SHIPPED}", f"--results={a_list}"], "not a `lerobot-jiti-report compare` result"),
    ]
    for args, message in cases:
        result = _card(*args)
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_shipped_card_is_the_shipped_run():
    """The shipped checkpoint's card names the tau it runs with and the figures of the run it comes from."""
    card = (SHIPPED / "README.md").read_text()
    config = json.loads((SHIPPED / "config.json").read_text())
    assert f"threshold tau = {config['threshold']}" in card
    jiti_row = next(line for line in comparison_markdown(json.loads(SHIPPED_RESULTS.read_text())).splitlines()
                    if line.startswith("| jiti |"))
    assert jiti_row in card
