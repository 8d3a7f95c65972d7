"""The plugin's tools parse LeRobot's flag style and answer a mistyped or renamed option with one short line
that names the option meant (`lerobot_jiti/cli_parser.py`), through the tools' own `main` (the installed
scripts' entry points, `tests/cli/test_entry_points.py`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lerobot_jiti.cli_parser import FlagParser
from lerobot_jiti.data.annotate import main as annotate_main
from lerobot_jiti.data.collect import main as collect_main
from lerobot_jiti.data.stats import main as stats_main
from lerobot_jiti.report.cli import main as report_main
from tests.cli_calls import call_main

SAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "libero_elegant_sample"


def one_error_line(result) -> str:
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "usage:" not in result.stderr and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def test_a_mistyped_option_names_the_one_meant_even_when_it_is_required(tmp_path):
    line = one_error_line(call_main(annotate_main, f"--dataset.root={SAMPLE}", f"--new_rot={tmp_path / 'out'}"))
    assert "unknown option --new_rot: did you mean --new_root?" in line and "lerobot-jiti-annotate --help" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("main", "args", "meant"), [
    (annotate_main, ["--root=x", "--output-root=y"], "unknown option --root: it is --dataset.root now"),
    (collect_main, ["--output-root=x"], "unknown option --output-root: it is --dataset.root now"),
    (collect_main, ["--dataset.root=x", "--episodes-per-task=2"], "did you mean --episodes_per_task?"),
    (report_main, ["rank", "--policy=x", "--dataset.root=y"], "unknown option --policy: it is --policy.path now"),
], ids=["annotate-renamed", "collect-renamed", "collect-hyphens", "report-rank-renamed"])
def test_an_old_spelling_is_refused_with_its_new_name(main, args, meant, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert meant in one_error_line(call_main(main, *args))
    assert list(tmp_path.iterdir()) == []  # refused before anything was written


def test_a_switch_reads_bare_true_and_false_and_never_eats_the_next_word():
    as_json = call_main(stats_main, "--json", str(SAMPLE))
    assert as_json.returncode == 0, as_json.stderr
    assert json.loads(as_json.stdout) == json.loads(call_main(stats_main, str(SAMPLE), "--json=true").stdout)
    as_table = call_main(stats_main, str(SAMPLE), "--json=false")
    assert as_table.returncode == 0 and as_table.stdout.lstrip().startswith("|"), as_table.stdout[:200]


def test_an_option_outside_the_style_is_refused_where_it_is_defined():
    parser = FlagParser(prog="lerobot-jiti-example")
    with pytest.raises(ValueError, match="--output_root"):
        parser.add_argument("--output-root")
    with pytest.raises(ValueError, match="--dataset.root"):
        parser.add_argument("--Dataset.Root")
    parser.add_argument("--dataset.root", dest="root")
    assert parser.parse_args(["--dataset.root=/d"]).root == "/d"
    with pytest.raises(SystemExit):
        parser.parse_args(["--dataset.ro=/d"])  # prefixes are not accepted (allow_abbrev=False)
