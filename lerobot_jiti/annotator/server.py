"""The annotator's HTTP server: a JSON API over one dataset and its segments file, plus the static web page.

Standard library only (`http.server`); one `AnnotatorApp` holds the state, the handler only routes.

    GET  /                               the page (static/index.html, app.js, style.css)
    GET  /api/dataset                    dataset, cameras, episodes with labelling state, preset, settings
    GET  /api/episodes/<e>               one episode: length, task preset, video spans / image cameras, segments
    PUT  /api/episodes/<e>/segments      replace the episode's segments {"segments": [...], "revision": n}
    GET  /api/curves?episode=&gamma=&scheme=   per-frame reward and MC return of one episode
    GET  /api/summary?gamma=&scheme=     per-episode and total reward statistics
    GET  /api/frame?episode=&camera=&frame=    one stored frame of an image (non-video) camera
    GET  /media/<video path>             a video file of the dataset, with HTTP Range (needed to seek in mp4)
    POST /api/export                     write the rewarded dataset {"output_root": ..., "reward_scheme": ...}

Mutating requests must be JSON and same-origin (a web page elsewhere cannot post to the annotator).
"""

from __future__ import annotations

import json
import logging
import re
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, quote, unquote, urlsplit

from lerobot_jiti.annotator import curves, presets
from lerobot_jiti.annotator.source import DatasetSource
from lerobot_jiti.annotator.store import SegmentStore, StoreConflict
from lerobot_jiti.data import segments as seg
from lerobot_jiti.data.annotate import annotate

logger = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).parent / "static"
STATIC_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                ".css": "text/css; charset=utf-8"}
MAX_BODY_BYTES = 1 << 20
CHUNK_BYTES = 1 << 16


class ApiError(Exception):
    def __init__(self, status: HTTPStatus, message: str):
        super().__init__(message)
        self.status = status


def default_export_root(dataset_root: Path) -> Path:
    return Path(dataset_root).with_name(f"{Path(dataset_root).name}_rewarded")


class AnnotatorApp:
    """The annotator's state: the dataset (read-only), the segments store, the preset and viewer defaults."""

    def __init__(self, source: DatasetSource, store: SegmentStore, preset: presets.Preset | None,
                 gamma: float, reward_scheme: str):
        curves.check_settings(gamma, reward_scheme)
        self.source = source
        self.store = store
        self.preset = preset
        self.gamma = gamma
        self.reward_scheme = reward_scheme
        self._export_lock = threading.Lock()

    def _episode(self, episode: int):
        if episode not in self.source.episodes:
            raise ApiError(HTTPStatus.NOT_FOUND, f"the dataset has no episode {episode}")
        return self.source.episodes[episode]

    def _episode_row(self, episode: int) -> dict:
        ep = self.source.episodes[episode]
        own = self.store.episode_segments(episode)
        return {
            "episode": episode, "length": ep.length, "task": ep.task,
            "title": presets.episode_title(self.preset, ep.task),
            "labelled": bool(own), "segments": len(own),
            "elegant_frames": sum(s["end"] - s["start"] for s in own if s["label"] == "elegant"),
        }

    def dataset(self) -> dict:
        return {
            "repo_id": self.source.repo_id,
            "root": str(self.source.root),
            "fps": self.source.fps,
            "cameras": [{"key": key, "kind": "video"} for key in self.source.video_keys]
            + [{"key": key, "kind": "image"} for key in self.source.image_keys],
            "episodes": [self._episode_row(e) for e in sorted(self.source.episodes)],
            "preset": {"name": self.preset.name, "description": self.preset.description} if self.preset else None,
            "labels": list(seg.LABELS),
            "segments_file": str(self.store.path),
            "segments_origin": self.store.origin,
            "revision": self.store.revision,
            "gamma": self.gamma,
            "reward_scheme": self.reward_scheme,
            "reward_schemes": list(curves.SCHEMES),
            "has_reward_column": self.source.has_reward_column,
            "export_root": str(default_export_root(self.source.root)),
        }

    def episode(self, episode: int) -> dict:
        ep = self._episode(episode)
        return {
            "episode": episode,
            "length": ep.length,
            "task": ep.task,
            "task_preset": presets.task_preset(self.preset, ep.task).to_json(),
            "videos": {key: {"url": "/media/" + quote(span.path), "from_timestamp": span.from_timestamp,
                             "to_timestamp": span.to_timestamp} for key, span in ep.videos.items()},
            "images": self.source.image_keys,
            "segments": self.store.episode_segments(episode),
            "revision": self.store.revision,
        }

    def save_segments(self, episode: int, body: dict) -> dict:
        self._episode(episode)
        if not isinstance(body, dict) or "segments" not in body or not isinstance(body.get("revision"), int):
            raise ApiError(HTTPStatus.BAD_REQUEST, 'expected {"segments": [...], "revision": <int>}')
        try:
            revision = self.store.replace_episode(episode, body["segments"], body["revision"])
        except seg.SegmentsError as err:
            raise ApiError(HTTPStatus.BAD_REQUEST, str(err)) from err
        except StoreConflict as err:
            raise ApiError(HTTPStatus.CONFLICT, str(err)) from err
        return {"segments": self.store.episode_segments(episode), "revision": revision,
                "episode_row": self._episode_row(episode)}

    def curves(self, episode: int, gamma: float, scheme: str) -> dict:
        self._episode(episode)
        stored_rewards = self.source.stored_rewards()
        stored = stored_rewards[episode] if stored_rewards is not None else None
        try:
            return curves.episode_curves(self.store.segments, self.source.episode_lengths, episode, gamma, scheme,
                                         stored)
        except ValueError as err:
            raise ApiError(HTTPStatus.BAD_REQUEST, str(err)) from err

    def summary(self, gamma: float, scheme: str) -> dict:
        tasks = {e: presets.episode_title(self.preset, ep.task) for e, ep in self.source.episodes.items()}
        try:
            return curves.dataset_summary(self.store.segments, self.source.episode_lengths, tasks, gamma, scheme)
        except ValueError as err:
            raise ApiError(HTTPStatus.BAD_REQUEST, str(err)) from err

    def export(self, body: dict) -> dict:
        if not isinstance(body, dict):
            raise ApiError(HTTPStatus.BAD_REQUEST, 'expected {"output_root": ..., "reward_scheme": ...}')
        scheme = body.get("reward_scheme") or self.reward_scheme
        output = Path(body.get("output_root") or default_export_root(self.source.root)).expanduser()
        if not self._export_lock.acquire(blocking=False):
            raise ApiError(HTTPStatus.CONFLICT, "an export is already running")
        try:
            segments_path = self.store.ensure_written()
            out = annotate(self.source.root, segments_path, output.resolve(),
                           repo_id=f"{self.source.repo_id}_rewarded", reward_scheme=scheme)
        except FileExistsError as err:
            raise ApiError(HTTPStatus.CONFLICT, str(err)) from err
        except (seg.SegmentsError, ValueError, FileNotFoundError) as err:
            raise ApiError(HTTPStatus.BAD_REQUEST, str(err)) from err
        except StoreConflict as err:
            raise ApiError(HTTPStatus.CONFLICT, str(err)) from err
        finally:
            self._export_lock.release()
        rewarded = sum(int((r > 0).sum()) for r in
                       seg.scheme_rewards(self.store.segments, self.source.episode_lengths, scheme).values())
        logger.info("Exported %s (%d rewarded frames)", out, rewarded)
        return {"output_root": str(out), "reward_scheme": scheme, "segments_file": str(segments_path),
                "rewarded_frames": rewarded, "segments": len(self.store.segments)}


def _query(url: str) -> dict[str, str]:
    return {k: v[-1] for k, v in parse_qs(urlsplit(url).query).items()}


def _number(query: dict[str, str], name: str, kind: type, default=None):
    if name not in query:
        if default is None:
            raise ApiError(HTTPStatus.BAD_REQUEST, f"missing query parameter {name!r}")
        return default
    try:
        return kind(query[name])
    except ValueError as err:
        raise ApiError(HTTPStatus.BAD_REQUEST, f"query parameter {name}={query[name]!r} is not a {kind.__name__}") \
            from err


class AnnotatorHandler(BaseHTTPRequestHandler):
    app: AnnotatorApp  # set on the subclass made by `make_server`
    server_version = "lerobot-jiti-annotator"
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 (BaseHTTPRequestHandler's signature)
        logger.debug("%s %s", self.address_string(), format % args)

    # --- responses --------------------------------------------------------------------------------------
    def _send_bytes(self, status: HTTPStatus, data: bytes, content_type: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)

    def _send_json(self, payload: dict, status: HTTPStatus = HTTPStatus.OK) -> None:
        self._send_bytes(status, json.dumps(payload).encode(), "application/json")

    def _send_error(self, err: ApiError) -> None:
        self._send_json({"error": str(err)}, err.status)

    def _read_json(self) -> dict:
        length = int(self.headers.get("Content-Length") or 0)
        if length > MAX_BODY_BYTES:
            self.close_connection = True  # the unread body must not be taken for the next request
            raise ApiError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, "request body too large")
        body = self.rfile.read(length)
        if self.headers.get_content_type() != "application/json":
            raise ApiError(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "send the body as application/json")
        origin = self.headers.get("Origin")
        if origin and urlsplit(origin).netloc != self.headers.get("Host"):
            raise ApiError(HTTPStatus.FORBIDDEN, f"cross-origin request from {origin} refused")
        try:
            return json.loads(body or b"null")
        except json.JSONDecodeError as err:
            raise ApiError(HTTPStatus.BAD_REQUEST, f"request body is not JSON: {err}") from err

    def _send_file(self, path: Path, content_type: str) -> None:
        """A file, honouring a single `Range: bytes=a-b` (browsers seek in mp4 through range requests)."""
        size = path.stat().st_size
        start, end, status = 0, size - 1, HTTPStatus.OK
        requested = self.headers.get("Range")
        if requested:
            match = re.fullmatch(r"bytes=(\d*)-(\d*)", requested.strip())
            if match and (match[1] or match[2]):
                if match[1]:
                    start = int(match[1])
                    end = min(int(match[2]), size - 1) if match[2] else size - 1
                else:  # suffix range: the last N bytes
                    start = max(size - int(match[2]), 0)
                status = HTTPStatus.PARTIAL_CONTENT
            if not match or start > end or start >= size:
                self.send_response(HTTPStatus.REQUESTED_RANGE_NOT_SATISFIABLE)
                self.send_header("Content-Range", f"bytes */{size}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Content-Length", str(end - start + 1))
        if status == HTTPStatus.PARTIAL_CONTENT:
            self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.end_headers()
        if self.command == "HEAD":
            return
        with path.open("rb") as stream:
            stream.seek(start)
            remaining = end - start + 1
            try:
                while remaining > 0:
                    chunk = stream.read(min(CHUNK_BYTES, remaining))
                    if not chunk:
                        break
                    self.wfile.write(chunk)
                    remaining -= len(chunk)
            except (BrokenPipeError, ConnectionResetError):
                logger.debug("client closed the connection during %s", path.name)

    # --- routing ----------------------------------------------------------------------------------------
    def _route_get(self) -> None:
        path = urlsplit(self.path).path
        query = _query(self.path)
        app = self.app
        if path in ("/", "/index.html"):
            self._send_bytes(HTTPStatus.OK, (STATIC_DIR / "index.html").read_bytes(), STATIC_TYPES[".html"])
        elif path.startswith("/static/"):
            name = path.removeprefix("/static/")
            file = STATIC_DIR / name
            if "/" in name or file.suffix not in STATIC_TYPES or not file.is_file():
                raise ApiError(HTTPStatus.NOT_FOUND, f"no static file {name!r}")
            self._send_bytes(HTTPStatus.OK, file.read_bytes(), STATIC_TYPES[file.suffix])
        elif path.startswith("/media/"):
            try:
                file = app.source.video_file(unquote(path.removeprefix("/media/")))
            except KeyError:
                raise ApiError(HTTPStatus.NOT_FOUND, "not a video file of this dataset") from None
            self._send_file(file, "video/mp4")
        elif path == "/api/dataset":
            self._send_json(app.dataset())
        elif match := re.fullmatch(r"/api/episodes/(\d+)", path):
            self._send_json(app.episode(int(match[1])))
        elif path == "/api/curves":
            self._send_json(app.curves(_number(query, "episode", int), _number(query, "gamma", float, app.gamma),
                                       query.get("scheme", app.reward_scheme)))
        elif path == "/api/summary":
            self._send_json(app.summary(_number(query, "gamma", float, app.gamma),
                                        query.get("scheme", app.reward_scheme)))
        elif path == "/api/frame":
            try:
                data, content_type = app.source.frame_image(_number(query, "episode", int), query.get("camera", ""),
                                                            _number(query, "frame", int))
            except KeyError as err:
                raise ApiError(HTTPStatus.NOT_FOUND, str(err.args[0])) from None
            self._send_bytes(HTTPStatus.OK, data, content_type, {"Cache-Control": "max-age=3600"})
        else:
            raise ApiError(HTTPStatus.NOT_FOUND, f"no such page {path!r}")

    def _handle(self, route) -> None:
        try:
            route()
        except ApiError as err:
            self._send_error(err)
        except (BrokenPipeError, ConnectionResetError):
            logger.debug("client went away")
        except Exception as err:  # a bug must not kill the server mid-annotation: report it to the page
            logger.exception("annotator request %s %s failed", self.command, self.path)
            self._send_error(ApiError(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(err).__name__}: {err}"))

    def do_GET(self) -> None:  # noqa: N802 (http.server's naming)
        self._handle(self._route_get)

    def do_HEAD(self) -> None:  # noqa: N802
        self._handle(self._route_get)

    def do_PUT(self) -> None:  # noqa: N802
        def route():
            match = re.fullmatch(r"/api/episodes/(\d+)/segments", urlsplit(self.path).path)
            if not match:
                raise ApiError(HTTPStatus.NOT_FOUND, f"cannot PUT {self.path}")
            self._send_json(self.app.save_segments(int(match[1]), self._read_json()))

        self._handle(route)

    def do_POST(self) -> None:  # noqa: N802
        def route():
            if urlsplit(self.path).path != "/api/export":
                raise ApiError(HTTPStatus.NOT_FOUND, f"cannot POST {self.path}")
            self._send_json(self.app.export(self._read_json()))

        self._handle(route)


def make_server(app: AnnotatorApp, host: str, port: int) -> ThreadingHTTPServer:
    """A threaded server for `app` bound to host:port (port 0 picks a free one)."""
    handler = type("BoundAnnotatorHandler", (AnnotatorHandler,), {"app": app})
    server = ThreadingHTTPServer((host, port), handler)
    server.daemon_threads = True
    return server
