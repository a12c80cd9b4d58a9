"""The labeling UI's HTTP server (Python's standard library; the page is static/).

Only the data folder's images, its labels API and the page's own static files are served:
image names are plain file names checked against the folder's listing, never paths. It listens
on 127.0.0.1 unless told otherwise. The API is listed in the README (Labeling UI).
"""

import http.server
import ipaddress
import json
import pathlib
import threading
import urllib.parse

from perception.datasets.coco import WriteJsonAtomically
from scrapsort.labeling.autolabel import DetectionsToInstances
from scrapsort.labeling.jobs import (
    ACTIVE_MODEL_FILE_NAME,
    JOB_KINDS,
    JobError,
    JobManager,
    LoadModel,
)
from scrapsort.labeling.store import LabelError, LabelStore, RevisionConflictError, UtcNow

STATIC_DIR = pathlib.Path(__file__).parent / "static"
STATIC_FILES = {"index.html": "text/html; charset=utf-8",
                "app.js": "text/javascript; charset=utf-8",
                "app.css": "text/css; charset=utf-8"}
IMAGE_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
# Largest accepted upload and JSON request body, bytes.
MAX_UPLOAD_BYTES = 20 * 1024 * 1024
MAX_JSON_BYTES = 8 * 1024 * 1024


class HttpError(Exception):
    def __init__(self, status: int, message: str, **extra):
        super().__init__(message)
        self.status, self.extra = status, extra


class LabelingApp:
    """What the request handler serves: the store, the jobs and the auto-labeling model."""

    def __init__(self, store: LabelStore, model_file: pathlib.Path | None = None):
        self.store = store
        self.jobs = JobManager(store)
        self._model_lock = threading.Lock()
        self._model_cache: tuple[str, object] | None = None
        if model_file is not None:
            model_file = pathlib.Path(model_file).resolve()
            LoadModel(model_file, store.classes)  # Fail now, not later.
            WriteJsonAtomically(store.labels_dir / ACTIVE_MODEL_FILE_NAME, {
                "job_id": None, "kind": model_file.name, "model_file": str(model_file),
                "metrics": None, "promoted_at": UtcNow()})

    def State(self) -> dict:
        return {"classes": list(self.store.classes), "images": self.store.Summary(),
                "active_model": self.jobs.ActiveModel(), "job_kinds": list(JOB_KINDS)}

    def _Model(self):
        active = self.jobs.ActiveModel()
        if active is None:
            raise HttpError(409, "no model to auto-label with: train one on verified images "
                                 "(Train) and use it, or start with --model FILE")
        path = pathlib.Path(active["model_file"])
        if not path.is_absolute():
            path = self.store.data_dir / path
        key = f"{path}:{path.stat().st_mtime if path.exists() else 0}"
        with self._model_lock:
            if self._model_cache is None or self._model_cache[0] != key:
                model = LoadModel(path, self.store.classes)
                self._model_cache = (key, model)
            name = active["kind"] if active.get("job_id") is None else (
                f"{active['kind']} (job {active['job_id']})")
            return name, self._model_cache[1]

    def AutoLabel(self, name: str) -> dict:
        rgb = self.store.LoadRgb(name)
        model_name, model = self._Model()
        instances = DetectionsToInstances(model.Predict(rgb), model_name)
        return {"model": model_name, "instances": [i.ToJson() for i in instances]}


class Handler(http.server.BaseHTTPRequestHandler):
    server_version = "scrapsort-label"
    app: LabelingApp  # Set on the subclass that MakeServer builds.

    def log_message(self, format, *args):  # noqa: A002 - the base class's signature.
        pass  # Quiet: the terminal shows the URL and errors only.

    # ---- plumbing ----------------------------------------------------------------------

    def _Send(self, status: int, body: bytes, content_type: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(body)

    def _SendJson(self, status: int, data) -> None:
        self._Send(status, json.dumps(data).encode(), "application/json")

    def _Body(self, limit: int) -> bytes:
        length = self.headers.get("Content-Length")
        if length is None or not length.isdigit():
            raise HttpError(411, "the request needs a Content-Length")
        if int(length) > limit:
            raise HttpError(413, f"the request body is over the {limit // (1024 * 1024)} MB "
                                 "limit")
        return self.rfile.read(int(length))

    def _Json(self) -> dict:
        try:
            data = json.loads(self._Body(MAX_JSON_BYTES) or b"{}")
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise HttpError(400, "the request body is not JSON") from None
        if not isinstance(data, dict):
            raise HttpError(400, "the request body must be a JSON object")
        return data

    def _Dispatch(self, method: str) -> None:
        parsed = urllib.parse.urlsplit(self.path)
        parts = [urllib.parse.unquote(part) for part in parsed.path.split("/") if part]
        query = urllib.parse.parse_qs(parsed.query)
        try:
            self._Route(method, parts, query)
        except RevisionConflictError as error:
            self._SendJson(409, {"error": str(error), "revision": error.current})
        except HttpError as error:
            self._SendJson(error.status, {"error": str(error), **error.extra})
        except JobError as error:
            self._SendJson(409, {"error": str(error)})
        except LabelError as error:
            status = 404 if str(error).startswith("no image") else 400
            self._SendJson(status, {"error": str(error)})
        except BrokenPipeError:
            pass

    def do_GET(self):  # noqa: N802 - http.server's naming.
        self._Dispatch("GET")

    def do_PUT(self):  # noqa: N802
        self._Dispatch("PUT")

    def do_POST(self):  # noqa: N802
        self._Dispatch("POST")

    # ---- routes ------------------------------------------------------------------------

    def _Route(self, method: str, parts: list[str], query: dict) -> None:
        app = self.app
        match method, parts:
            case "GET", []:
                self._Static("index.html")
            case "GET", ["static", name]:
                self._Static(name)
            case "GET", ["api", "state"]:
                self._SendJson(200, app.State())
            case "GET", ["api", "images", name]:
                path = app.store.ImagePath(name)
                self._Send(200, path.read_bytes(), IMAGE_TYPES[path.suffix.lower()])
            case "GET", ["api", "labels", name]:
                self._SendJson(200, _LabelsJson(app.store.Load(name)))
            case "PUT", ["api", "labels", name]:
                body = self._Json()
                labels = app.store.Save(name, body.get("revision"), body.get("instances"))
                self._SendJson(200, {"revision": labels.revision,
                                     "updated_at": labels.updated_at})
            case "POST", ["api", "autolabel", name]:
                self._Body(MAX_JSON_BYTES)
                self._SendJson(200, app.AutoLabel(name))
            case "POST", ["api", "upload"]:
                name = (query.get("name") or [""])[0]
                data = self._Body(MAX_UPLOAD_BYTES)
                try:
                    self._SendJson(200, {"name": app.store.AddImage(name, data)})
                except LabelError as error:
                    status = 409 if "already exists" in str(error) else 415
                    raise HttpError(status, str(error)) from None
            case "GET", ["api", "jobs"]:
                self._SendJson(200, {"jobs": app.jobs.List()})
            case "GET", ["api", "jobs", job_id]:
                self._SendJson(200, app.jobs.Get(job_id))
            case "POST", ["api", "jobs"]:
                request = self._Json()
                self._SendJson(200, app.jobs.Schedule(request.get("kind"),
                                                      request.get("epochs")))
            case "POST", ["api", "jobs", job_id, "promote"]:
                self._Body(MAX_JSON_BYTES)
                self._SendJson(200, {"active_model": app.jobs.Promote(job_id)})
            case _:
                raise HttpError(404 if method == "GET" else 405, f"no {method} {self.path}")

    def _Static(self, name: str) -> None:
        if name not in STATIC_FILES:
            raise HttpError(404, f"no static file {name!r}")
        self._Send(200, (STATIC_DIR / name).read_bytes(), STATIC_FILES[name])


def _LabelsJson(labels) -> dict:
    return {"image": labels.image, "width": labels.width, "height": labels.height,
            "revision": labels.revision, "updated_at": labels.updated_at,
            "status": labels.status,
            "instances": [instance.ToJson() for instance in labels.instances]}


def IsLoopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def MakeServer(app: LabelingApp, host: str = "127.0.0.1",
               port: int = 8765) -> http.server.ThreadingHTTPServer:
    """The server, bound and ready to ``serve_forever``; port 0 picks a free port."""
    handler = type("BoundHandler", (Handler,), {"app": app})
    server = http.server.ThreadingHTTPServer((host, port), handler)
    server.daemon_threads = True
    return server
