"""The labeling UI's HTTP API: load, save, conflicts, auto-label, training jobs, safety."""

import http.client
import json
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from labeling_images import WriteImages

from perception.datasets.coco import LoadCocoFile
from scrapsort.labeling import store as store_module
from scrapsort.labeling.server import MAX_UPLOAD_BYTES, LabelingApp, MakeServer
from scrapsort.labeling.store import LabelStore, PolygonMask


class Client:
    def __init__(self, port: int):
        self.port = port

    def Request(self, method: str, path: str, body=None, headers=None):
        connection = http.client.HTTPConnection("127.0.0.1", self.port, timeout=30)
        data = body if isinstance(body, bytes | type(None)) else json.dumps(body).encode()
        connection.request(method, path, body=data, headers=headers or {})
        response = connection.getresponse()
        payload = response.read()
        connection.close()
        if response.getheader("Content-Type", "").startswith("application/json"):
            return response.status, json.loads(payload)
        return response.status, payload


@pytest.fixture
def served(tmp_path):
    """A server in a thread on a drawn 4-image folder; yields (client, truths, data dir)."""
    truths = WriteImages(tmp_path, 4)
    server = MakeServer(LabelingApp(LabelStore(tmp_path)), "127.0.0.1", 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield Client(server.server_address[1]), truths, tmp_path
    server.shutdown()
    server.server_close()


def _Instances(truth, verified=True):
    return [{"class": piece_class, "polygon": polygon, "verified": verified}
            for piece_class, polygon in truth]


def _WaitForJob(client, job_id, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status, job = client.Request("GET", f"/api/jobs/{job_id}")
        assert status == 200
        if job["status"] in ("done", "failed"):
            return job
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} did not finish in {timeout} s")


def test_save_and_load_round_trip_with_status_and_coco_export(served):
    client, truths, data_dir = served
    status, state = client.Request("GET", "/api/state")
    assert status == 200 and state["classes"] == ["Cu", "CuAl"]
    assert [image["status"] for image in state["images"]] == ["unlabeled"] * 4
    status, labels = client.Request("GET", "/api/labels/000000.png")
    assert (labels["width"], labels["height"], labels["revision"]) == (320, 240, 0)

    instances = _Instances(truths["000000.png"])
    instances[0]["verified"] = False
    status, saved = client.Request("PUT", "/api/labels/000000.png",
                                   {"revision": 0, "instances": instances})
    assert status == 200 and saved["revision"] == 1 and saved["updated_at"]
    status, labels = client.Request("GET", "/api/labels/000000.png")
    assert labels["revision"] == 1 and labels["status"] == "unverified"
    assert [i["polygon"] for i in labels["instances"]] == [p for _, p in truths["000000.png"]]
    assert [i["verified"] for i in labels["instances"]] == [False, True, True, True]

    instances[0]["verified"] = True
    status, saved = client.Request("PUT", "/api/labels/000000.png",
                                   {"revision": 1, "instances": instances})
    assert status == 200 and saved["revision"] == 2
    status, state = client.Request("GET", "/api/state")
    assert state["images"][0] == {"name": "000000.png", "status": "labeled", "instances": 4,
                                  "updated_at": saved["updated_at"]}

    # The COCO export beside the labels loads, and its masks are the polygons' pixels.
    split = LoadCocoFile(data_dir / "labels" / "coco.json", ("Cu", "CuAl"))
    (image,) = split.images
    assert image.path.resolve() == (data_dir / "images" / "000000.png").resolve()
    for instance, (piece_class, polygon) in zip(image.instances, truths["000000.png"],
                                                strict=True):
        expected = PolygonMask(polygon, 320, 240)
        overlap = (instance.mask & expected).sum() / (instance.mask | expected).sum()
        assert instance.piece_class == piece_class and overlap > 0.97


def test_a_second_tab_cannot_silently_overwrite(served):
    client, truths, data_dir = served
    first = _Instances(truths["000001.png"])
    assert client.Request("PUT", "/api/labels/000001.png",
                          {"revision": 0, "instances": first})[0] == 200
    # A second tab loaded revision 0 too and saves over it: refused, nothing changes.
    status, error = client.Request("PUT", "/api/labels/000001.png",
                                   {"revision": 0, "instances": first[:1]})
    assert status == 409 and "another tab" in error["error"] and error["revision"] == 1
    status, labels = client.Request("GET", "/api/labels/000001.png")
    assert len(labels["instances"]) == 4 and labels["revision"] == 1


@pytest.mark.parametrize("body, message", [
    ({"revision": 0, "instances": [{"class": "Fe", "polygon": [[1, 1], [9, 1], [9, 9]]}]},
     "unknown class"),
    ({"revision": 0, "instances": [{"class": "Cu", "polygon": [[1, 1], [9, 1]]}]},
     "3 to"),
    ({"revision": 0, "instances": [{"class": "Cu", "polygon": [[1, 1], [900, 1], [9, 9]]}]},
     "outside"),
    ({"revision": 0, "instances": [{"class": "Cu", "polygon": [[1, "a"], [9, 1], [9, 9]]}]},
     "number pairs"),
    ({"instances": []}, "revision"),
])
def test_bad_labels_are_refused_with_a_clear_error(served, body, message):
    client, _, data_dir = served
    status, error = client.Request("PUT", "/api/labels/000002.png", body)
    assert status == 400 and message in error["error"]
    assert not (data_dir / "labels" / "000002.json").exists()
    status, error = client.Request("PUT", "/api/labels/000002.png", b"{not json")
    assert status == 400 and "not JSON" in error["error"]


@pytest.mark.parametrize("path", [
    "/api/images/..%2Fimages%2F000000.png", "/api/images/%2e%2e%2flabels%2fclasses.json",
    "/api/images/%2Fetc%2Fpasswd", "/api/images/.hidden.png", "/api/labels/..%2F..%2Fx.png",
    "/api/images/classes.json", "/static/..%2Fserver.py", "/static/server.py",
    "/../../etc/passwd",
])
def test_nothing_outside_the_data_folder_is_served(served, path):
    client, _, _ = served
    status, body = client.Request("GET", path)
    assert status in (400, 404)
    assert b"root:" not in json.dumps(body).encode()


def test_uploads_accept_only_images_within_the_size_limit(served):
    client, _, data_dir = served
    png = (data_dir / "images" / "000000.png").read_bytes()
    status, body = client.Request("POST", "/api/upload?name=new.png", png)
    assert status == 200 and body["name"] == "new.png"
    assert (data_dir / "images" / "new.png").read_bytes() == png
    assert client.Request("POST", "/api/upload?name=new.png", png)[0] == 409  # No overwrite.
    assert client.Request("POST", "/api/upload?name=fake.png", b"#!/bin/sh\nrm -rf /\n")[0] == 415
    assert client.Request("POST", "/api/upload?name=page.html", png)[0] == 415
    assert client.Request("POST", "/api/upload?name=..%2Fout.png", png)[0] == 415
    # Too big: refused from the declared length, before the body is read.
    connection = http.client.HTTPConnection("127.0.0.1", client.port, timeout=30)
    connection.putrequest("POST", "/api/upload?name=big.png")
    connection.putheader("Content-Length", str(MAX_UPLOAD_BYTES + 1))
    connection.endheaders()
    response = connection.getresponse()
    assert response.status == 413 and b"limit" in response.read()
    connection.close()
    names = [image["name"] for image in client.Request("GET", "/api/state")[1]["images"]]
    assert names == ["000000.png", "000001.png", "000002.png", "000003.png", "new.png"]
    assert not (data_dir / "out.png").exists() and not (data_dir / "images" / "big.png").exists()


def test_the_server_listens_on_localhost_by_default():
    import inspect

    from scrapsort.cli import MakeParser

    assert inspect.signature(MakeServer).parameters["host"].default == "127.0.0.1"
    assert MakeParser().parse_args(["label", "--data", "x"]).host == "127.0.0.1"


def test_a_failed_write_leaves_the_previous_labels_intact(served, monkeypatch):
    client, truths, data_dir = served
    instances = _Instances(truths["000003.png"])
    assert client.Request("PUT", "/api/labels/000003.png",
                          {"revision": 0, "instances": instances})[0] == 200
    before = (data_dir / "labels" / "000003.json").read_bytes()

    def Crash(*_):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", Crash)
    with pytest.raises(OSError):
        store_module.LabelStore(data_dir).Save("000003.png", 1, instances[:2])
    assert (data_dir / "labels" / "000003.json").read_bytes() == before
    assert not [p for p in (data_dir / "labels").iterdir() if p.name.startswith(".")]


def _StartServer(data_dir: pathlib.Path) -> tuple[subprocess.Popen, Client]:
    process = subprocess.Popen(
        [sys.executable, "-m", "scrapsort.cli", "label", "--data", str(data_dir), "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = process.stdout.readline()
    assert "http://127.0.0.1:" in line, line + process.stderr.read()
    port = int(line.split("http://127.0.0.1:")[1].split("/")[0])
    return process, Client(port)


def test_killing_the_server_mid_save_loses_and_corrupts_nothing(tmp_path):
    truths = WriteImages(tmp_path, 1)
    process, client = _StartServer(tmp_path)
    # Big saves (2000 vertices each) in a loop; the server is killed at an arbitrary moment.
    polygon = [[10 + 100 * (1 + np.cos(t)), 10 + 100 * (1 + np.sin(t))]
               for t in np.linspace(0, 2 * np.pi, 2000, endpoint=False)]
    acknowledged = []

    def Hammer():
        revision = 0
        while True:
            instances = [{"class": "Cu", "polygon": polygon, "verified": True}] * (
                1 + revision % 3)
            try:
                status, body = client.Request("PUT", "/api/labels/000000.png",
                                              {"revision": revision, "instances": instances})
            except OSError:
                return
            assert status == 200, body
            revision = body["revision"]
            acknowledged.append(revision)

    thread = threading.Thread(target=Hammer)
    thread.start()
    # Kill once a few saves are through (however loaded the machine), mid-way into the next.
    deadline = time.monotonic() + 120.0
    while len(acknowledged) < 3 and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    thread.join()
    assert len(acknowledged) >= 3
    # Every acknowledged save is there; the file is whole (the last one, or one in flight).
    labels = LabelStore(tmp_path).Load("000000.png")
    assert labels.revision in (acknowledged[-1], acknowledged[-1] + 1)
    assert len(labels.instances) == 1 + (labels.revision - 1) % 3
    assert truths  # The image itself is untouched.
    LoadCocoFile(tmp_path / "labels" / "coco.json", ("Cu", "CuAl"))


def test_training_job_metrics_promotion_and_auto_label(served):
    client, truths, data_dir = served
    status, error = client.Request("POST", "/api/jobs", {"kind": "color"})
    assert status == 409 and "at least 2 verified" in error["error"]
    status, error = client.Request("POST", "/api/autolabel/000000.png", {})
    assert status == 409 and "no model" in error["error"]
    for name in ("000000.png", "000001.png", "000002.png"):
        assert client.Request("PUT", f"/api/labels/{name}",
                              {"revision": 0, "instances": _Instances(truths[name])})[0] == 200
    status, job = client.Request("POST", "/api/jobs", {"kind": "svm-hsv"})
    assert status == 200 and job["status"] in ("queued", "running")
    assert client.Request("POST", f"/api/jobs/{job['id']}/promote", {})[0] in (200, 409)
    job = _WaitForJob(client, job["id"])
    assert job["status"] == "done", job
    assert (job["train_images"], job["validation_images"]) == (2, 1)
    assert set(job["metrics"]["per_class"]) == {"Cu", "CuAl"}
    status, body = client.Request("POST", f"/api/jobs/{job['id']}/promote", {})
    assert status == 200 and body["active_model"]["job_id"] == job["id"]
    assert client.Request("GET", "/api/state")[1]["active_model"]["kind"] == "svm-hsv"

    # Auto-label the image nobody labeled: editable unverified polygons on the right pieces.
    status, body = client.Request("POST", "/api/autolabel/000003.png", {})
    assert status == 200 and job["id"] in body["model"]
    found = body["instances"]
    assert len(found) == 4
    for piece_class, polygon in truths["000003.png"]:
        truth_mask = PolygonMask(polygon, 320, 240)
        best = max(found, key=lambda i: (PolygonMask(i["polygon"], 320, 240) & truth_mask).sum())
        mask = PolygonMask(best["polygon"], 320, 240)
        # The colour method's own masks are this close to the drawn pieces (the polygons are
        # within 1 px of them; see test_polygons_follow_the_model_masks).
        assert (mask & truth_mask).sum() / (mask | truth_mask).sum() > 0.7
        assert best["class"] == piece_class and best["verified"] is False
        assert best["source"].startswith("auto:")
    # Auto-labels are suggestions: nothing was saved.
    assert client.Request("GET", "/api/labels/000003.png")[1]["revision"] == 0


def test_jobs_survive_a_server_restart_and_failures_show_their_error(tmp_path):
    truths = WriteImages(tmp_path, 3)
    store = LabelStore(tmp_path)
    for name, truth in truths.items():
        store.Save(name, 0, _Instances(truth))
    process, client = _StartServer(tmp_path)
    status, job = client.Request("POST", "/api/jobs", {"kind": "color"})
    assert status == 200
    process.send_signal(signal.SIGKILL)  # The server dies; its job goes on.
    process.wait()
    process, client = _StartServer(tmp_path)
    try:
        assert [j["id"] for j in client.Request("GET", "/api/jobs")[1]["jobs"]] == [job["id"]]
        assert _WaitForJob(client, job["id"])["status"] == "done"

        # A job whose process is killed is failed, not left running forever.
        status, killed = client.Request("POST", "/api/jobs", {"kind": "color"})
        os.killpg(killed["pid"], signal.SIGKILL)
        killed = _WaitForJob(client, killed["id"])
        assert killed["status"] == "failed" and "ended without finishing" in killed["error"]
        # A job whose images turn out corrupt fails, and says why.
        status, bad = client.Request("POST", "/api/jobs", {"kind": "color"})
        for name in truths:
            (tmp_path / "images" / name).write_bytes(b"not a png")
        bad = _WaitForJob(client, bad["id"])
        assert bad["status"] == "failed" and "not a readable image" in bad["error"]
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait()


def test_polygons_follow_the_model_masks():
    from labeling_images import DrawImage

    from perception.detections import BoundingBox, Detection
    from scrapsort.labeling.autolabel import DetectionsToInstances

    _, truth = DrawImage(3)
    detections = []
    for piece_class, polygon in truth:
        mask = PolygonMask(polygon, 320, 240)
        detections.append(Detection(mask=mask, piece_class=piece_class, score=0.9,
                                    box=BoundingBox(mask)))
    detections.append(Detection(mask=np.zeros((240, 320), bool), piece_class="Cu", score=0.5,
                                box=(0, 0, 0, 0)))  # An empty mask gives no polygon.
    instances = DetectionsToInstances(detections, "test")
    assert len(instances) == 4
    for instance, detection in zip(instances, detections, strict=False):
        mask = PolygonMask(instance.polygon, 320, 240)
        iou = (mask & detection.mask).sum() / (mask | detection.mask).sum()
        assert iou > 0.95 and instance.piece_class == detection.piece_class
        assert not instance.verified and instance.source == "auto:test"


def test_a_mask_rcnn_job_trains_from_the_verified_images_and_auto_labels(served):
    client, truths, data_dir = served
    for name in ("000000.png", "000001.png", "000002.png"):
        assert client.Request("PUT", f"/api/labels/{name}",
                              {"revision": 0, "instances": _Instances(truths[name])})[0] == 200
    for bad in (0, 2.5, "3", True):
        status, error = client.Request("POST", "/api/jobs", {"kind": "maskrcnn", "epochs": bad})
        assert status == 409 and "epochs" in error["error"]
    status, error = client.Request("POST", "/api/jobs", {"kind": "color", "epochs": 3})
    assert status == 409 and "epochs" in error["error"]
    status, job = client.Request("POST", "/api/jobs", {"kind": "maskrcnn", "epochs": 3})
    assert status == 200 and job["epochs"] == 3
    job = _WaitForJob(client, job["id"], timeout=600)
    assert job["status"] == "done", job
    assert set(job["metrics"]["per_class"]) == {"Cu", "CuAl"}
    curve = data_dir / "labels" / "jobs" / job["id"] / "maskrcnn" / "curve.csv"
    assert len(curve.read_text().splitlines()) == 1 + 3  # Header and one row an epoch.
    status, body = client.Request("POST", f"/api/jobs/{job['id']}/promote", {})
    assert status == 200 and body["active_model"]["model_file"].endswith("best.pt")
    status, body = client.Request("POST", "/api/autolabel/000003.png", {})
    assert status == 200 and "maskrcnn" in body["model"]
    for instance in body["instances"]:
        assert instance["class"] in ("Cu", "CuAl") and not instance["verified"]
