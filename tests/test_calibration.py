"""`lerobot-jiti-calibrate`: tau from the dq distribution of non-intervening runs, with the policy's own rule."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_jiti.calibration import CalibrationError, read_q_sequences, replay_fluctuations, threshold_for_rate
from lerobot_jiti.calibration import main as calibrate
from tests.cli_calls import call_main
from tests.policies.test_jiti_policy import make_policy
from tests.sampling.test_samplers import smolvla_batch

CALIBRATE = str(Path(sys.executable).with_name("lerobot-jiti-calibrate"))


def test_fluctuations_and_threshold_by_hand():
    np.testing.assert_allclose(replay_fluctuations([[1.0, 1.2, 0.8, 2.0]], history_window=2), [0.0, 0.2, 0.3, 1.0],
                               rtol=1e-6)
    dq = np.array([0.0, 0.2, 0.3, 1.0])
    assert threshold_for_rate(dq, 0.5) == pytest.approx(0.25)  # halfway 0.2 .. 0.3: 0.3 and 1.0 exceed it
    assert threshold_for_rate(dq, 0.2) == 1.0  # floor(0.8) = 0 decisions may exceed
    with pytest.raises(CalibrationError, match="in \\(0, 1\\)"):
        threshold_for_rate(dq, 1.0)


def run_episode(policy, batch: dict, decisions: int) -> list[dict]:
    """`decisions` decisions on a fixed sequence of observations (the state drifts, seeded)."""
    generator = torch.Generator().manual_seed(1)
    policy.reset()
    for _ in range(decisions):
        observation = dict(batch)
        observation["observation.state"] = batch["observation.state"] + torch.randn(
            batch["observation.state"].shape, generator=generator)
        policy.predict_action_chunk(observation)
    return policy.episode_statistics


def test_calibrated_tau_gives_the_target_rate_on_the_same_observations(tiny_smolvla, tmp_path):
    batch = smolvla_batch(tiny_smolvla)
    watching = make_policy(tiny_smolvla, mode="jiti", threshold=math.inf, history_window=3)
    logged = run_episode(watching, batch, decisions=12)
    assert not any(flag for row in logged for flag in row["intervened"])
    np.testing.assert_allclose(replay_fluctuations([row["q"] for row in logged], 3),
                               [dq for row in logged for dq in row["dq"]], rtol=1e-6)

    stats = tmp_path / "stats"
    stats.mkdir()
    (stats / "jiti_episodes.jsonl").write_text("".join(json.dumps(row) + "\n" for row in logged))
    result = subprocess.run([CALIBRATE, str(stats), "--target_rate", "0.25", "--history_windows", "3,5"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["episodes"] == 2 and [w["history_window"] for w in report["windows"]] == [3, 5]
    window = report["windows"][0]
    assert window["decisions"] == 24 and window["rate_on_calibration_data"] <= 0.25

    # The base's default chunks do not depend on what was executed (paired noise), so on the same
    # observations the calibrated tau intervenes at exactly the calibration rate.
    from lerobot.configs import PreTrainedConfig

    from lerobot_jiti.policies.jiti.modeling_jiti import JitiPolicy

    watching.save_pretrained(tmp_path / "checkpoint")  # the same critic, copied with the calibrated settings
    saved = call_main(calibrate, str(stats), "--target_rate", "0.25", "--history_windows", "3,5",
                      "--checkpoint", str(tmp_path / "checkpoint"), "--save", str(tmp_path / "calibrated"), "--embed_base")
    assert saved.returncode == 0, saved.stderr
    assert json.loads(saved.stdout)["checkpoint"] == str(tmp_path / "calibrated")
    config = PreTrainedConfig.from_pretrained(tmp_path / "calibrated")
    assert (config.mode.value if hasattr(config.mode, "value") else config.mode) == "jiti"
    assert (config.threshold, config.history_window) == (window["threshold"], window["history_window"])
    assert PreTrainedConfig.from_pretrained(tmp_path / "checkpoint").threshold == math.inf  # source untouched
    assert (tmp_path / "calibrated" / "base_policy" / "model.safetensors").is_file() and config.embed_base_policy
    card = (tmp_path / "calibrated" / "README.md").read_text()  # the card states what the copy runs with
    assert f"threshold tau = {window['threshold']}" in card and f"history window k = {window['history_window']}" in card
    assert "threshold tau = inf" in (tmp_path / "checkpoint" / "README.md").read_text()
    assert "# JITI Elegance Critic for the embedded base policy (`base_policy/` of this repo)" in card
    acting = JitiPolicy.from_pretrained(tmp_path / "calibrated")
    assert Path(acting.config.base_policy_path) == tmp_path / "calibrated" / "base_policy"  # self-contained
    rows = run_episode(acting, batch, decisions=12)
    realized = sum(r["interventions"] for r in rows) / sum(r["decisions"] for r in rows)
    assert realized == pytest.approx(window["rate_on_calibration_data"])
    assert realized > 0


def test_unusable_statistics_are_explained(tmp_path):
    off = tmp_path / "off.jsonl"
    off.write_text(json.dumps({"q": [float("nan")] * 3, "dq": [float("nan")] * 3}) + "\n")
    with pytest.raises(CalibrationError, match="--policy.mode=jiti --policy.threshold=inf"):
        read_q_sequences([off])
    missing = call_main(calibrate, str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    bad = call_main(calibrate, str(off), "--history_windows", "0")
    assert bad.returncode == 2 and "--history_windows must list integers >= 1" in bad.stderr
    good = tmp_path / "good.jsonl"
    good.write_text(json.dumps({"q": [1.0, 1.5, 0.5, 2.0], "dq": []}) + "\n")
    alone = call_main(calibrate, str(good), "--checkpoint", str(tmp_path))
    assert alone.returncode == 2 and "--checkpoint and --save go together" in alone.stderr
    window = call_main(calibrate, str(good), "--history_windows", "3", "--window", "5")
    assert window.returncode == 2 and "--window 5 is not among" in window.stderr
    (tmp_path / "ckpt").mkdir()
    (tmp_path / "ckpt" / "config.json").write_text(json.dumps({"type": "diffusion"}))
    not_jiti = call_main(calibrate, str(good), "--checkpoint", str(tmp_path / "ckpt"), "--save", str(tmp_path / "new"))
    assert not_jiti.returncode == 2 and "not a jiti checkpoint" in not_jiti.stderr
    assert not (tmp_path / "new").exists()
    (tmp_path / "ckpt" / "config.json").write_text(json.dumps({"type": "jiti", "base_policy_path": str(tmp_path / "gone")}))
    no_base = call_main(calibrate, str(good), "--checkpoint", str(tmp_path / "ckpt"), "--save", str(tmp_path / "new"),
                        "--embed_base")
    assert no_base.returncode == 2 and "is not a local folder" in no_base.stderr
    assert not (tmp_path / "new").exists() and not (tmp_path / "new.partial").exists()
