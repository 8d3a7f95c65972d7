"""Fixtures of the annotator tests: frame-coded datasets, the annotator CLI as a process, a headless chromium."""

from __future__ import annotations

import hashlib
import os
import queue
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[2]
LIBERO_VIDEO_SAMPLE = REPO / "tests" / "fixtures" / "libero_elegant_video_sample"
#: Screenshots the tests take, for people to look at (`LEROBOT_JITI_ARTIFACTS` moves them).
ARTIFACTS = Path(os.environ.get("LEROBOT_JITI_ARTIFACTS", REPO / "test-artifacts")) / "annotator"


@pytest.fixture(scope="session")
def coded_video_dataset(tmp_path_factory) -> Path:
    """2 cameras (video), episodes of 30 and 24 frames in ONE mp4 per camera, frames showing their index."""
    from lerobot_jiti.testing.frame_coded_dataset import build_frame_coded_dataset

    return build_frame_coded_dataset(tmp_path_factory.mktemp("coded") / "video")


@pytest.fixture(scope="session")
def coded_image_dataset(tmp_path_factory) -> Path:
    """The same episodes stored as PNG images in the parquet files (no videos)."""
    from lerobot_jiti.testing.frame_coded_dataset import build_frame_coded_dataset

    return build_frame_coded_dataset(tmp_path_factory.mktemp("coded") / "image", use_videos=False)


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every file under `root` (to prove a dataset was not modified)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


class AnnotatorProcess:
    """`lerobot-jiti-annotator ...` running in the background; `url` once it printed its ready line."""

    def __init__(self, args: list[str]):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.process = subprocess.Popen([str(BIN / "lerobot-jiti-annotator"), "--port", "0", *args],
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self._lines: queue.Queue[str] = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._pump, args=(self.process.stdout, self._lines.put), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.process.stderr, self.stderr.append), daemon=True).start()
        self.url = self._wait_ready()

    @staticmethod
    def _pump(stream, sink) -> None:
        for line in stream:
            sink(line)

    def _wait_ready(self, timeout: float = 120.0) -> str:
        try:
            while True:
                line = self._lines.get(timeout=timeout)
                if line.startswith("Annotator ready: "):
                    return line.removeprefix("Annotator ready: ").strip()
        except queue.Empty:
            self.stop()
            raise AssertionError("the annotator did not start:\n" + "".join(self.stderr[-40:])) from None

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
        return self.process.wait()


@pytest.fixture
def annotator() -> Iterator:
    """Start annotators with `annotator(args)`; all are stopped (and must stop cleanly) at the end."""
    started: list[AnnotatorProcess] = []

    def start(args: list[str]) -> AnnotatorProcess:
        started.append(AnnotatorProcess(args))
        return started[-1]

    yield start
    for process in started:
        assert process.stop() == 0, "".join(process.stderr[-40:])


def chromium_path() -> str | None:
    return os.environ.get("LEROBOT_JITI_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="session")
def browser():
    """Debian's chromium, headless, driven by Playwright (which cannot download its own browsers here)."""
    executable = chromium_path()
    if executable is None:
        message = "no chromium: install Debian's (apt-get install chromium) or set LEROBOT_JITI_CHROMIUM"
        if os.environ.get("LEROBOT_JITI_REQUIRE_BROWSER") == "1":
            pytest.fail(message)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        instance = playwright.chromium.launch(
            executable_path=executable, headless=True,
            args=["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--mute-audio"],
        )
        yield instance
        instance.close()


@pytest.fixture
def page(browser):
    """A fresh browser context and page; JavaScript errors on the page fail the test."""
    context = browser.new_context(viewport={"width": 1440, "height": 900})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.set_default_timeout(20_000)
    yield page
    context.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS
