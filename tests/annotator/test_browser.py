"""End-to-end: `lerobot-jiti-annotator` in a real headless chromium, driven with the keyboard like a person.

The frame-coded datasets show their own (episode, frame) on every camera, so the test reads back from the
rendered `<video>` / `<img>` elements which frame is on screen, for both cameras, after every move.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_jiti.data.annotate import REWARD
from lerobot_jiti.testing import frame_coded_dataset as coded

from .conftest import LIBERO_VIDEO_SAMPLE, tree_digest

CAMERAS = ("observation.images.front", "observation.images.wrist")

# Reads the stripes of a camera element (see lerobot_jiti/testing/frame_coded_dataset.py) -> [episode, frame].
DECODE_JS = f"""(key) => {{
  const el = document.querySelector(`[data-camera="${{key}}"]`);
  const canvas = document.createElement("canvas");
  canvas.width = {coded.WIDTH}; canvas.height = {coded.HEIGHT};
  const ctx = canvas.getContext("2d", {{ willReadFrequently: true }});
  ctx.drawImage(el, 0, 0, {coded.WIDTH}, {coded.HEIGHT});
  const green = (x, y) => ctx.getImageData(x, y, 1, 1).data[1];
  const read = (bits, row) => {{
    const width = {coded.WIDTH} / bits;
    let value = 0;
    for (let bit = 0; bit < bits; bit++) if (green(bit * width + width / 2, row) > 128) value |= 1 << bit;
    return value;
  }};
  return [read({coded.EPISODE_BITS}, {3 * coded.HEIGHT // 4}), read({coded.FRAME_BITS}, {coded.HEIGHT // 4})];
}}"""


def shown(page) -> list[tuple[int, int]]:
    """(episode, frame) on screen for every camera, once the page says its seek finished."""
    page.wait_for_selector("body[data-ready='1']")
    return [tuple(page.evaluate(DECODE_JS, key)) for key in CAMERAS]


def at_frame(page, frame: int) -> None:
    page.wait_for_selector(f"body[data-ready='1'][data-frame='{frame}']")


def press(page, *keys: str) -> None:
    for key in keys:
        page.keyboard.press(key)


def saved_segments(path) -> list[dict]:
    return json.loads(path.read_text())["segments"]


def test_keyboard_segment_reload_undo_export(annotator, page, coded_video_dataset, tmp_path, artifacts):
    source_before = tree_digest(coded_video_dataset)
    segments_file = tmp_path / "segments.json"
    server = annotator(["--dataset.repo_id=local/coded", f"--dataset.root={coded_video_dataset}",
                        f"--segments={segments_file}", "--labeller=tester"])
    page.goto(server.url)
    page.wait_for_selector("body[data-episode='0'][data-ready='1']")
    assert shown(page) == [(0, 0), (0, 0)]
    assert page.inner_text("#task-title") == "carrot in basket"  # so100_real preset picked from the instruction
    assert "basket" in page.inner_text("#task-itc")

    # Episode 1 starts 3 s into the SAME mp4 as episode 0: every position below is a seek inside its range.
    press(page, "n")
    page.wait_for_selector("body[data-episode='1'][data-ready='1']")
    assert shown(page) == [(1, 0), (1, 0)]
    press(page, *["ArrowRight"] * 5)
    at_frame(page, 5)
    assert shown(page) == [(1, 5), (1, 5)]
    press(page, "i", "Shift+ArrowRight")
    at_frame(page, 15)
    assert shown(page) == [(1, 15), (1, 15)]
    press(page, "ArrowLeft", "ArrowLeft", "ArrowLeft")
    at_frame(page, 12)
    assert shown(page) == [(1, 12), (1, 12)]
    press(page, "o", "c")  # criterion: task_sequence -> target_pose
    assert page.input_value("#criterion") == "target_pose"
    press(page, "1")
    page.wait_for_selector("#segments li[data-start='5'][data-end='13'][data-label='elegant']")
    assert saved_segments(segments_file) == [
        {"episode": 1, "start": 5, "end": 13, "label": "elegant", "criterion": "target_pose",
         "labelled_by": "human:tester"}]
    assert "1 / 2 episodes labelled" in page.inner_text("#episode-progress")

    # A pending in-mark and the position survive a reload.
    press(page, "End")
    at_frame(page, 23)
    press(page, "ArrowLeft", "ArrowLeft", "i")
    at_frame(page, 21)
    page.reload()
    page.wait_for_selector("body[data-episode='1'][data-frame='21'][data-ready='1']")
    assert shown(page) == [(1, 21), (1, 21)]
    assert page.inner_text("#marks-label").startswith("in 21")
    page.wait_for_selector("#segments li[data-start='5'][data-end='13']")

    # Label the pending range as a violation, then undo it.
    press(page, "ArrowRight", "o", "0")
    page.wait_for_selector("#segments li[data-start='21'][data-end='23'][data-label='violation']")
    assert [s["label"] for s in saved_segments(segments_file)] == ["elegant", "violation"]
    page.screenshot(path=str(artifacts / "annotate_coded_dataset.png"))
    press(page, "u")
    page.wait_for_selector("#segments li[data-start='21']", state="detached")
    assert [(s["start"], s["end"]) for s in saved_segments(segments_file)] == [(5, 13)]

    # Playback runs both cameras in step and stops at the episode's end (not in episode 2's frames).
    press(page, "Home")
    at_frame(page, 0)
    press(page, " ")
    at_frame(page, 23)
    assert shown(page) == [(1, 23), (1, 23)]

    # Export through the page; the new dataset's next.reward is the segment.
    output = tmp_path / "rewarded"
    page.fill("#export-root", str(output))
    page.click("#export")
    page.wait_for_selector("#export-result.ok")
    assert str(output) in page.inner_text("#export-result")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    exported = LeRobotDataset("local/coded_rewarded", root=output, video_backend="pyav")
    columns = exported.hf_dataset.select_columns(["episode_index", "frame_index", REWARD]).with_format("numpy")
    episode, frame = np.asarray(columns["episode_index"]), np.asarray(columns["frame_index"])
    reward = np.asarray(columns[REWARD]).reshape(-1)
    expected = ((episode == 1) & (frame >= 5) & (frame <= 12)).astype(np.float32)
    assert len(reward) == 54 and np.array_equal(reward, expected)
    assert json.loads((output / "meta" / "elegance_segments.json").read_text())["segments"] == \
        saved_segments(segments_file)
    # Exporting again to the same folder is refused, with the reason on the page.
    page.click("#export")
    page.wait_for_selector("#export-result.error")
    assert "already exists" in page.inner_text("#export-result")
    assert tree_digest(coded_video_dataset) == source_before  # the source was only read


def test_image_only_dataset_annotates_from_frames(annotator, page, coded_image_dataset, tmp_path):
    segments_file = tmp_path / "segments.json"
    server = annotator(["--dataset.repo_id=local/coded_images", f"--dataset.root={coded_image_dataset}",
                        f"--segments={segments_file}"])
    page.goto(server.url + "#episode=1&frame=7")
    page.wait_for_selector("body[data-episode='1'][data-frame='7'][data-ready='1']")
    assert page.locator("#cameras img").count() == 2 and page.locator("#cameras video").count() == 0
    assert shown(page) == [(1, 7), (1, 7)]
    press(page, "i", "ArrowRight", "ArrowRight", "ArrowRight", "o", "1")
    page.wait_for_selector("#segments li[data-start='7'][data-end='11']")
    assert [(s["episode"], s["start"], s["end"]) for s in saved_segments(segments_file)] == [(1, 7, 11)]
    press(page, " ")  # timer-driven playback for image cameras
    at_frame(page, 23)
    assert shown(page) == [(1, 23), (1, 23)]


@pytest.mark.parametrize("tab", ["annotate", "rewards", "dataset"])
def test_libero_screenshots(annotator, page, tmp_path, artifacts, tab):
    """What a user sees on real LIBERO-Elegant renders: the monitor's segments, the ITC text, the curves."""
    server = annotator(["--dataset.repo_id=local/libero_elegant_sample", f"--dataset.root={LIBERO_VIDEO_SAMPLE}",
                        f"--segments={tmp_path / 'segments.json'}"])
    monitor_segments = json.loads((LIBERO_VIDEO_SAMPLE / "meta" / "elegance_segments.json").read_text())["segments"]
    elegant = [s for s in monitor_segments if s["label"] == "elegant"]
    episode, start, end = elegant[-1]["episode"], elegant[-1]["start"], elegant[-1]["end"]
    frame = (start + end) // 2
    page.goto(server.url + f"#episode={episode}&frame={frame}&tab={tab}")
    if tab == "dataset":
        page.wait_for_selector("#summary-table tr.episode-row >> nth=2")
        labelled = len({s["episode"] for s in monitor_segments})
        assert f"{labelled} / 4 episodes labelled" in page.inner_text("#summary-totals")
        assert f"{len(elegant)} with an elegant segment" in page.inner_text("#summary-totals")
    else:
        page.wait_for_selector(f"body[data-episode='{episode}'][data-frame='{frame}'][data-ready='1']")
        assert page.inner_text("#task-title") == "T-0: pick up the ketchup and place it in the basket"
        itc = page.inner_text("#task-itc")
        assert "within 3 cm" in itc and "bbq sauce" in itc
        page.wait_for_selector(f"#segments li[data-start='{start}'][data-end='{end}'][data-label='elegant']",
                               state="attached")
        readout = page.inner_text("#curves-readout")
        assert readout.startswith(f"frame {frame}: reward 1") and "dataset column: reward 1" in readout
        if tab == "rewards":
            assert "frames differing from the dataset's next.reward" in page.inner_text("#episode-stats")
    page.wait_for_timeout(300)  # let the canvases settle before the picture
    page.screenshot(path=str(artifacts / f"libero_{tab}.png"))


def test_libero_non_basket_episode_shows_its_own_task(annotator, page, tmp_path, artifacts):
    """The video sample's T-1 episode (the cheese carried into a neighbour): its own task, ITC text and the
    monitor's violation segment, not T-0's."""
    server = annotator(["--dataset.repo_id=local/libero_elegant_sample", f"--dataset.root={LIBERO_VIDEO_SAMPLE}",
                        f"--segments={tmp_path / 'segments.json'}"])
    monitor_segments = json.loads((LIBERO_VIDEO_SAMPLE / "meta" / "elegance_segments.json").read_text())["segments"]
    (violation, *_) = [s for s in monitor_segments if s["episode"] == 3 and s["label"] == "violation"]
    frame = (violation["start"] + violation["end"]) // 2
    page.goto(server.url + f"#episode=3&frame={frame}&tab=annotate")
    page.wait_for_selector(f"body[data-episode='3'][data-frame='{frame}'][data-ready='1']")
    assert page.inner_text("#task-title") == "T-1: pick up the cream cheese and put it in the tray"
    assert "alphabet soup" in page.inner_text("#task-itc")  # its neighbours, not the basket scene's
    page.wait_for_selector(f"#segments li[data-start='{violation['start']}'][data-end='{violation['end']}']"
                           "[data-label='violation']", state="attached")
    page.screenshot(path=str(artifacts / "libero_t1_annotate.png"))
