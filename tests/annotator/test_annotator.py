"""The annotator without a browser: presets, the segments store, the HTTP API, the CLI's refusals, the plots."""

from __future__ import annotations

import io
import json
import subprocess
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lerobot_jiti.annotator import presets
from lerobot_jiti.annotator.cli import main as annotator_main
from lerobot_jiti.annotator.server import AnnotatorApp, make_server
from lerobot_jiti.annotator.source import DatasetSource
from lerobot_jiti.annotator.store import SegmentStore, StoreConflict, WriterLock, default_segments_path
from lerobot_jiti.data import segments as seg
from lerobot_jiti.envs.libero_elegant import constraints, tasks
from lerobot_jiti.testing.frame_coded_dataset import decode_frame

from tests.cli_calls import CliResult, call_main

from .conftest import BIN, LIBERO_VIDEO_SAMPLE, tree_digest

VIDEO = "videos/observation.images.front/chunk-000/file-000.mp4"


def run_cli(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    """The installed `lerobot-jiti-annotator` script in its own process."""
    return subprocess.run([str(BIN / "lerobot-jiti-annotator"), *args], capture_output=True, text=True,
                          timeout=timeout)


def call_cli(*args: str) -> CliResult:
    """The same command's `main(argv)` in this process (its refusals, without a 10 s interpreter start)."""
    return call_main(annotator_main, *args)


# --- presets --------------------------------------------------------------------------------------------------
def test_presets_match_instructions_and_describe_the_constraints():
    assert tuple(presets.CRITERIA) == constraints.CRITERIA
    assert presets.choose_preset("auto", ["Put the carrot in the basket"]) is presets.SO100_REAL
    assert presets.choose_preset("auto", ["pick up the ketchup and place it in the basket"]) is presets.LIBERO_ELEGANT
    # "put the bowl on the plate" is LIBERO's T-2 exactly and the real bowl task by keywords: exact wins the tie
    assert presets.choose_preset("auto", ["put the bowl on the plate"]) is presets.LIBERO_ELEGANT
    assert presets.choose_preset("auto", ["wave hello"]) is None
    assert presets.choose_preset("none", ["Put the carrot in the basket"]) is None
    with pytest.raises(ValueError, match="unknown preset"):
        presets.choose_preset("so101", [])

    real = presets.SO100_REAL
    assert [t.title for t in real.tasks] == ["carrot in basket", "corn on plate", "stack red on green",
                                             "stack blue on yellow", "bowl centred on plate", "close top drawer"]
    assert presets.task_preset(real, "Stack the RED cube on the green cube").title == "stack red on green"
    assert presets.task_preset(real, "close the top drawer of the cabinet").title == "close top drawer"
    assert presets.task_preset(real, "fold the towel") is presets.GENERIC_TASK
    assert presets.task_preset(None, "anything") is presets.GENERIC_TASK

    libero = {t.instruction: t for t in presets.LIBERO_ELEGANT.tasks}
    assert set(libero) == {task.instruction for task in tasks.TASKS.values()}
    t0 = libero[tasks.TASKS["T-0"].instruction].itc
    assert "within 3 cm" in t0 and "20 deg" in t0 and "bottom of the basket" in t0 and "free fall over 3 cm" in t0
    assert "turned at most 30 deg" in t0 and "turned" not in libero[tasks.TASKS["T-2"].instruction].itc  # a bowl
    push = libero[tasks.TASKS["T-6"].instruction].itc  # pushing: nothing is released, nothing rests in anything
    assert "Release" not in push and "bottom" not in push and "bowl" in push


# --- the store ------------------------------------------------------------------------------------------------
def test_store_validates_edits_and_never_clobbers(tmp_path):
    path = tmp_path / "segments.json"
    store = SegmentStore(path, {0: 30, 1: 24}, initial=[], labeller="alice")
    assert store.origin == "empty" and not path.exists()
    assert store.replace_episode(1, [{"start": 5, "end": 13, "label": "elegant", "criterion": "target_pose"}], 0) == 1
    assert seg.load(path) == [seg.Segment(1, 5, 13, "elegant", "target_pose", "human:alice")]
    written = path.read_bytes()

    bad_edits = [
        ([{"start": 5, "end": 13, "label": "elegant"}, {"start": 10, "end": 15, "label": "elegant"}], "overlap"),
        ([{"start": 20, "end": 30, "label": "elegant"}], "episode's length"),
        ([{"start": 1, "end": 2, "label": "great"}], "label 'great'"),
        ([{"start": 1, "end": 2, "label": "elegant", "score": 3}], "unknown keys"),
    ]
    for entries, message in bad_edits:
        with pytest.raises(seg.SegmentsError, match=message):
            store.replace_episode(1, entries, 1)
    with pytest.raises(StoreConflict, match="another tab"):
        store.replace_episode(0, [], 0)
    assert path.read_bytes() == written and store.revision == 1

    path.write_text(path.read_text().replace("target_pose", "collision_free"))  # someone edits the file meanwhile
    edited = path.read_bytes()
    with pytest.raises(StoreConflict, match="changed on disk"):
        store.replace_episode(0, [{"start": 0, "end": 3, "label": "violation"}], 1)
    assert path.read_bytes() == edited

    reopened = SegmentStore(path, {0: 30, 1: 24}, initial=[], labeller="bob")
    assert reopened.origin == "file" and reopened.segments[0].criterion == "collision_free"


# --- the HTTP API ---------------------------------------------------------------------------------------------
@pytest.fixture
def serve(tmp_path):
    """serve(dataset_root) -> base URL of an in-process annotator (segments in tmp_path)."""
    servers = []

    def start(root: Path, segments: Path | None = None) -> tuple[str, AnnotatorApp]:
        source = DatasetSource("local/test", root)
        store = SegmentStore(segments or tmp_path / f"segments_{len(servers)}.json", source.episode_lengths,
                             [], labeller="tester")
        app = AnnotatorApp(source, store, presets.choose_preset("auto", [e.task for e in source.episodes.values()]),
                           gamma=0.9, reward_scheme="segment")
        server = make_server(app, "127.0.0.1", 0)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_port}", app

    yield start
    for server in servers:
        server.shutdown()
        server.server_close()


def request(url: str, method: str = "GET", body=None, headers: dict | None = None) -> tuple[int, bytes, dict]:
    data = json.dumps(body).encode() if body is not None else None
    headers = {"Content-Type": "application/json", **(headers or {})} if data is not None else headers or {}
    try:
        with urllib.request.urlopen(urllib.request.Request(url, data=data, method=method, headers=headers)) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as err:
        return err.code, err.read(), dict(err.headers)


def test_video_range_requests_and_path_safety(serve, coded_video_dataset):
    base, _ = serve(coded_video_dataset)
    content = (coded_video_dataset / VIDEO).read_bytes()
    status, body, headers = request(f"{base}/media/{VIDEO}", headers={"Range": "bytes=10-19"})
    assert status == 206 and body == content[10:20] and headers["Content-Range"] == f"bytes 10-19/{len(content)}"
    status, body, _ = request(f"{base}/media/{VIDEO}", headers={"Range": "bytes=-7"})
    assert status == 206 and body == content[-7:]
    status, body, headers = request(f"{base}/media/{VIDEO}")
    assert status == 200 and body == content and headers["Accept-Ranges"] == "bytes"
    assert request(f"{base}/media/{VIDEO}", headers={"Range": f"bytes={len(content)}-"})[0] == 416
    for outside in ("meta/info.json", "videos/../meta/info.json", "%2e%2e/%2e%2e/etc/passwd"):
        assert request(f"{base}/media/{outside}")[0] == 404
    assert request(f"{base}/static/../server.py")[0] == 404


def test_segments_curves_and_summary_api(serve, coded_video_dataset):
    base, _ = serve(coded_video_dataset)
    episode = json.loads(request(f"{base}/api/episodes/1")[1])
    assert episode["length"] == 24 and episode["task_preset"]["title"] == "carrot in basket"
    assert episode["videos"]["observation.images.front"]["from_timestamp"] == pytest.approx(3.0)  # shares the mp4

    entry = {"start": 5, "end": 13, "label": "elegant"}
    assert request(f"{base}/api/episodes/1/segments", "PUT", {"segments": [entry], "revision": 0},
                   headers={"Content-Type": "text/plain"})[0] == 415
    assert request(f"{base}/api/episodes/1/segments", "PUT", {"segments": [entry], "revision": 0},
                   headers={"Origin": "http://evil.example"})[0] == 403
    status, body, _ = request(f"{base}/api/episodes/1/segments", "PUT",
                              {"segments": [{**entry, "end": 99}], "revision": 0})
    assert status == 400 and "needs 0 <= start < end <= 24" in json.loads(body)["error"]
    status, body, _ = request(f"{base}/api/episodes/1/segments", "PUT", {"segments": [entry], "revision": 0})
    saved = json.loads(body)
    assert status == 200 and saved["revision"] == 1 and saved["episode_row"]["labelled"]
    assert request(f"{base}/api/episodes/1/segments", "PUT", {"segments": [], "revision": 0})[0] == 409

    curves = json.loads(request(f"{base}/api/curves?episode=1&gamma=0.9")[1])
    reward = np.zeros(24)
    reward[5:13] = 1
    expected_return = np.array([sum(0.9 ** k * reward[t + k] for k in range(24 - t)) for t in range(24)])
    np.testing.assert_allclose(curves["reward"], reward)
    np.testing.assert_allclose(curves["mc_return"], expected_return, rtol=1e-5)
    binary = json.loads(request(f"{base}/api/curves?episode=1&gamma=0.9&scheme=binary")[1])
    assert np.flatnonzero(binary["reward"]).tolist() == [23]
    assert request(f"{base}/api/curves?episode=1&gamma=1.5")[0] == 400
    assert request(f"{base}/api/curves?episode=7")[0] == 404

    totals = json.loads(request(f"{base}/api/summary")[1])["totals"]
    assert totals["labelled_episodes"] == 1 and totals["rewarded_frames"] == 8 and totals["frames"] == 54


def test_export_api_binary_rewards(serve, coded_video_dataset, tmp_path):
    before = tree_digest(coded_video_dataset)
    base, app = serve(coded_video_dataset)
    request(f"{base}/api/episodes/1/segments", "PUT",
            {"segments": [{"start": 5, "end": 13, "label": "elegant"}], "revision": 0})
    output = tmp_path / "binary"
    status, body, _ = request(f"{base}/api/export", "POST", {"output_root": str(output), "reward_scheme": "binary"})
    assert status == 200, body
    assert json.loads(body)["rewarded_frames"] == 1
    exported = DatasetSource("local/binary", output)
    rewards = exported.stored_rewards()
    assert np.flatnonzero(rewards[1]).tolist() == [23] and not rewards[0].any()
    status, body, _ = request(f"{base}/api/export", "POST", {"output_root": str(output)})
    assert status == 409 and "already exists" in json.loads(body)["error"]
    assert tree_digest(coded_video_dataset) == before


def test_image_frames_are_served_from_the_parquet_files(serve, coded_image_dataset):
    base, _ = serve(coded_image_dataset)
    dataset = json.loads(request(f"{base}/api/dataset")[1])
    assert [c["kind"] for c in dataset["cameras"]] == ["image", "image"]
    status, body, headers = request(f"{base}/api/frame?episode=1&camera=observation.images.wrist&frame=7")
    assert status == 200 and headers["Content-Type"] == "image/png"
    assert decode_frame(np.asarray(Image.open(io.BytesIO(body)).convert("RGB"))) == (1, 7)
    assert request(f"{base}/api/frame?episode=1&camera=observation.images.wrist&frame=24")[0] == 404
    assert request(f"{base}/api/frame?episode=1&camera=observation.state&frame=0")[0] == 404


def test_labelling_starts_from_the_datasets_own_labels(reward_dataset, tmp_path):
    from lerobot_jiti.annotator.cli import initial_segments

    libero = DatasetSource("local/libero", LIBERO_VIDEO_SAMPLE)
    assert initial_segments(libero) == seg.load(LIBERO_VIDEO_SAMPLE / seg.SEGMENTS_FILE)
    rewarded = DatasetSource("local/rewarded", reward_dataset)  # next.reward but no segments file
    segments = initial_segments(rewarded)
    assert segments and all(s.labelled_by == "dataset:next.reward" for s in segments)
    assert seg.segment_rewards(segments, rewarded.episode_lengths).keys() == rewarded.stored_rewards().keys()
    for episode, rewards in seg.segment_rewards(segments, rewarded.episode_lengths).items():
        np.testing.assert_array_equal(rewards, rewarded.stored_rewards()[episode])


# --- the CLI's refusals ---------------------------------------------------------------------------------------
def test_corrupt_segments_file_is_reported_not_overwritten(coded_video_dataset, tmp_path):
    for content, message in (
        ('{"format": "lerobot-jiti/elegance-segments@1", "segments": [', "not valid JSON"),
        ('{"format": "lerobot-jiti/elegance-segments@1", "segments": '
         '[{"episode": 1, "start": 20, "end": 40, "label": "elegant"}]}', "needs 0 <= start < end <= 24"),
    ):
        path = tmp_path / "segments.json"
        path.write_text(content)
        result = call_cli("--dataset.repo_id=local/coded", f"--dataset.root={coded_video_dataset}",
                          f"--segments={path}", "--port=0")
        assert result.returncode == 2, result.stderr
        assert message in result.stderr and "will not overwrite it" in result.stderr
        assert path.read_text() == content


def test_second_annotator_on_the_same_file_is_refused(annotator, coded_video_dataset, tmp_path):
    segments = tmp_path / "segments.json"
    args = ["--dataset.repo_id=local/coded", f"--dataset.root={coded_video_dataset}", f"--segments={segments}"]
    first = annotator(args)
    second = call_cli(*args, "--port=0")
    assert second.returncode == 2
    assert f"another annotator (pid {first.process.pid}, {first.url})" in second.stderr
    assert first.stop() == 0
    WriterLock(segments).release()  # the lock went with the first server: a new writer gets it


def test_default_labels_and_lock_live_in_the_users_data_folder(annotator, coded_video_dataset, user_data_home):
    """Without --segments nothing is written into or beside the dataset: the labels file and its lock go to the
    data home (LEROBOT_JITI_DATA here), named by the dataset's folder and path, and the log says where."""
    beside = sorted(p.name for p in coded_video_dataset.parent.iterdir())
    server = annotator(["--dataset.repo_id=local/coded", f"--dataset.root={coded_video_dataset}"])
    (lock,) = (user_data_home / "annotations").glob(f"{coded_video_dataset.name}-*.elegance_segments.json.lock")
    segments = lock.with_name(lock.name.removesuffix(".lock"))
    assert any(str(segments) in line for line in server.stderr), "".join(server.stderr)
    assert sorted(p.name for p in coded_video_dataset.parent.iterdir()) == beside
    assert default_segments_path(coded_video_dataset) == segments
    twin = coded_video_dataset.parent / "elsewhere" / coded_video_dataset.name  # same folder name, other dataset
    assert default_segments_path(twin) != segments


def test_refuses_paths_inside_the_source_and_non_datasets(coded_video_dataset, tmp_path):
    inside = call_cli("--dataset.repo_id=local/coded", f"--dataset.root={coded_video_dataset}",
                      f"--segments={coded_video_dataset / 'meta' / 'segments.json'}")
    assert inside.returncode == 2 and "inside the dataset, which the annotator never writes" in inside.stderr
    not_dataset = call_cli("--dataset.repo_id=local/none", f"--dataset.root={tmp_path}")
    assert not_dataset.returncode == 2 and "is not a LeRobotDataset folder (no meta/info.json)" in not_dataset.stderr


def test_help_explains_every_option():
    installed = run_cli("--help", timeout=60)  # the installed script itself, once
    for args, options in ((["--help"], ["--dataset.repo_id", "--dataset.root", "--segments", "--preset", "--gamma",
                                        "--reward_scheme", "--host", "--port", "--labeller", "--open"]),
                          (["plot", "--help"], ["--output_dir", "--episodes", "--gamma", "--segments"])):
        result = installed if args == ["--help"] else call_cli(*args)
        assert result.returncode == 0
        for option in options:
            assert option in result.stdout


# --- plots ----------------------------------------------------------------------------------------------------
def test_plot_writes_episode_and_summary_pngs(tmp_path):
    out = tmp_path / "plots"
    result = call_cli("plot", "--dataset.repo_id=local/libero", f"--dataset.root={LIBERO_VIDEO_SAMPLE}",
                      f"--segments={tmp_path / 'none.json'}", f"--output_dir={out}", "--episodes=1,2", "--gamma=0.95")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["segments"] == "dataset"
    assert sorted(Path(p).name for p in report["plots"]) == ["episode_001.png", "episode_002.png", "summary.png"]
    for path in report["plots"]:
        image = Image.open(path)
        assert image.format == "PNG" and image.size[0] > 600
        # not a blank canvas: the curves and shaded segments put many colours on it
        assert len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 50
    bad = call_cli("plot", "--dataset.repo_id=local/libero", f"--dataset.root={LIBERO_VIDEO_SAMPLE}",
                   f"--output_dir={out}", "--episodes=7")
    assert bad.returncode == 2 and "--episodes [7] are not in the dataset" in bad.stderr
