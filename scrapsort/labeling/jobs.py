"""Training jobs scheduled from the labeling UI, run as detached processes.

A job is a folder ``labels/jobs/<id>/`` whose ``job.json`` is the whole truth about it: the
server writes it when it schedules the job, the job process rewrites it (atomically) as it
goes, and any server started later reads it back. The process runs in its own session, so it
outlives the server that started it; a job whose process is gone without finishing is marked
failed. ``labels/active_model.json`` names the model that auto-labeling uses.

The job fits one of the colour models (perception/color), or trains Mask R-CNN (the
``default`` configuration, from scratch), on the verified images and scores the model on
held-out verified images. Mask R-CNN chooses its best epoch by those same held-out images (a
job of a handful of images has no others to spare), so its job score leans optimistic; the
evaluation harness's figures (`scrapsort evaluate`) come from a test split no choice saw.
"""

import json
import os
import pathlib
import secrets
import subprocess
import sys
import threading
import time
import traceback
import zlib

import numpy as np

from perception.color.models import COLOR_MODELS, FitColorModel, LoadColorModel
from perception.datasets.coco import (
    MANIFEST_FILE_NAME,
    MANIFEST_FORMAT,
    MANIFEST_VERSION,
    LoadCocoFile,
    ValidationCount,
    WriteJsonAtomically,
)
from perception.evaluation.run import Evaluate
from scrapsort.labeling.store import LabelError, LabelStore, UtcNow

MASK_RCNN = "maskrcnn"
JOB_KINDS = (*COLOR_MODELS, MASK_RCNN)
JOB_FILE_NAME = "job.json"
ACTIVE_MODEL_FILE_NAME = "active_model.json"
COLOR_MODEL_FILE_NAME = "model.model.json"
MASK_RCNN_RUN_DIR = "maskrcnn"
# Mask R-CNN configuration of a job started from the page, and its epochs unless the request
# names them (at most MASK_RCNN_MAX_EPOCHS).
MASK_RCNN_JOB_CONFIG = "default"
MASK_RCNN_JOB_EPOCHS = 40
MASK_RCNN_MAX_EPOCHS = 1000
MINIMUM_VERIFIED_IMAGES = 2
QUEUED, RUNNING, DONE, FAILED = "queued", "running", "done", "failed"


class JobError(LabelError):
    """A job request that cannot be carried out."""


def ModelFile(job_folder: pathlib.Path, kind: str) -> pathlib.Path:
    """Where a finished job of ``kind`` leaves its model."""
    if kind == MASK_RCNN:
        return job_folder / MASK_RCNN_RUN_DIR / "best.pt"
    return job_folder / COLOR_MODEL_FILE_NAME


def LoadModel(path: pathlib.Path, classes: tuple[str, ...]):
    """A saved colour model or Mask R-CNN checkpoint, checked against the classes."""
    if path.suffix == ".pt":
        from perception.maskrcnn.predictor import MaskRcnnPredictor

        return MaskRcnnPredictor.Load(path, expected_classes=classes)
    return LoadColorModel(path, expected_classes=classes)


def _ProcessAlive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class JobManager:
    """Schedules, lists and promotes the training jobs of one label store."""

    def __init__(self, store: LabelStore):
        self.store = store
        self.jobs_dir = store.labels_dir / "jobs"
        self.jobs_dir.mkdir(exist_ok=True)
        self._children: dict[str, subprocess.Popen] = {}
        self._lock = threading.Lock()

    def _JobPath(self, job_id: str) -> pathlib.Path:
        if not isinstance(job_id, str) or not job_id.replace("-", "").isalnum():
            raise JobError(f"{job_id!r} is not a job id")
        path = self.jobs_dir / job_id / JOB_FILE_NAME
        if not path.is_file():
            raise JobError(f"no job {job_id!r}")
        return path

    def Get(self, job_id: str) -> dict:
        path = self._JobPath(job_id)
        try:
            job = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            return {"id": job_id, "status": FAILED, "error": f"corrupt job file ({error})"}
        if job.get("status") in (QUEUED, RUNNING) and not self._Running(job):
            job.update(status=FAILED, finished_at=UtcNow(),
                       error="the training process ended without finishing (it was killed, "
                             "or its machine restarted); see log.txt")
            WriteJsonAtomically(path, job)
        job["active"] = (self.ActiveModel() or {}).get("job_id") == job_id
        return job

    def _Running(self, job: dict) -> bool:
        child = self._children.get(job["id"])
        if child is not None:
            return child.poll() is None  # Also reaps a finished child of this server.
        return _ProcessAlive(job.get("pid"))

    def List(self) -> list[dict]:
        jobs = []
        for folder in sorted(self.jobs_dir.iterdir(), reverse=True):
            if (folder / JOB_FILE_NAME).is_file():
                jobs.append(self.Get(folder.name))
        return jobs

    def Schedule(self, kind: str, epochs: int | None = None) -> dict:
        """Starts a job that trains ``kind`` on the verified images now saved.

        ``epochs`` applies to Mask R-CNN only (default MASK_RCNN_JOB_EPOCHS).
        """
        if kind not in JOB_KINDS:
            raise JobError(f"unknown model kind {kind!r} (available: {', '.join(JOB_KINDS)})")
        if epochs is not None and kind != MASK_RCNN:
            raise JobError(f"epochs apply to {MASK_RCNN} jobs only, not {kind!r}")
        if kind == MASK_RCNN:
            epochs = MASK_RCNN_JOB_EPOCHS if epochs is None else epochs
            if (isinstance(epochs, bool) or not isinstance(epochs, int)
                    or not 1 <= epochs <= MASK_RCNN_MAX_EPOCHS):
                raise JobError(f"epochs must be a whole number from 1 to "
                               f"{MASK_RCNN_MAX_EPOCHS}, not {epochs!r}")
        verified = self.store.VerifiedImages()
        if len(verified) < MINIMUM_VERIFIED_IMAGES:
            raise JobError(f"training needs at least {MINIMUM_VERIFIED_IMAGES} verified images, "
                           f"{len(verified)} are verified")
        with self._lock:
            job_id = f"{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(2)}"
            folder = self.jobs_dir / job_id
            folder.mkdir()
            job = {"id": job_id, "kind": kind, "status": QUEUED, "progress": 0.0,
                   "stage": "queued", "error": None, "created_at": UtcNow(),
                   "finished_at": None, "pid": None,
                   # The same verified images give the same split and the same model.
                   "seed": zlib.crc32(" ".join(labels.image for labels in verified).encode()),
                   "images": [labels.image for labels in verified], "metrics": None,
                   "epochs": epochs}
            WriteJsonAtomically(folder / JOB_FILE_NAME, job)
            with open(folder / "log.txt", "ab") as log:
                child = subprocess.Popen(
                    [sys.executable, "-m", "scrapsort.labeling.jobs", str(self.store.data_dir),
                     job_id], stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                    start_new_session=True)
            self._children[job_id] = child
            job["pid"] = child.pid
            _UpdateJob(folder, pid=child.pid)
        return self.Get(job_id)

    def ActiveModel(self) -> dict | None:
        path = self.store.labels_dir / ACTIVE_MODEL_FILE_NAME
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            return None

    def Promote(self, job_id: str) -> dict:
        job = self.Get(job_id)
        if job.get("status") != DONE:
            raise JobError(f"job {job_id} is {job.get('status')}, only a finished job's model "
                           "can be used")
        model_path = ModelFile(self.jobs_dir / job_id, job["kind"])
        LoadModel(model_path, self.store.classes)  # Still loadable.
        active = {"job_id": job_id, "kind": job["kind"], "metrics": job.get("metrics"),
                  "model_file": str(model_path.relative_to(self.store.data_dir)),
                  "promoted_at": UtcNow()}
        WriteJsonAtomically(self.store.labels_dir / ACTIVE_MODEL_FILE_NAME, active)
        return active


def _UpdateJob(folder: pathlib.Path, **changes) -> dict:
    path = folder / JOB_FILE_NAME
    job = json.loads(path.read_text())
    job.update(changes)
    WriteJsonAtomically(path, job)
    return job


def _Split(names: list[str], seed: int) -> tuple[list[str], list[str]]:
    order = list(np.random.default_rng(seed).permutation(len(names)))
    count = ValidationCount(len(names))
    validation = sorted(names[i] for i in order[:count])
    return sorted(set(names) - set(validation)), validation


def _TrainMaskRcnn(folder: pathlib.Path, classes: tuple[str, ...], job: dict):
    """Trains Mask R-CNN on the job's split (the job folder doubles as its dataset)."""
    from perception.maskrcnn.predictor import MaskRcnnPredictor
    from perception.maskrcnn.train import TrainMaskRcnn

    WriteJsonAtomically(folder / MANIFEST_FILE_NAME, {
        "format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "complete": True,
        "classes": list(classes), "fingerprint": f"labels-{job['id']}", "seed": job["seed"],
        "scenario": "labels"})

    def Progress(message: str) -> None:
        if message.startswith("epoch "):
            done, total = message.split()[1].rstrip(":").split("/")
            _UpdateJob(folder, stage=message.split(",")[0] + f" ({message.split(', ')[1]})",
                       progress=0.2 + 0.6 * int(done) / int(total))

    TrainMaskRcnn(dataset=folder, config_name=MASK_RCNN_JOB_CONFIG,
                  out=folder / MASK_RCNN_RUN_DIR, epochs=job["epochs"],
                  seed=job["seed"] % 2**31, progress=Progress)
    return MaskRcnnPredictor.Load(ModelFile(folder, MASK_RCNN), expected_classes=classes)


def RunJob(data_dir: pathlib.Path, job_id: str) -> None:
    """The job process: fit the model on the job's images, score it, save it."""
    store = LabelStore(data_dir)
    folder = store.labels_dir / "jobs" / job_id
    job = _UpdateJob(folder, status=RUNNING, stage="loading labels", progress=0.05,
                     pid=os.getpid())
    try:
        labels = {entry.image: entry for entry in store.VerifiedImages()}
        names = [name for name in job["images"] if name in labels]
        if len(names) < MINIMUM_VERIFIED_IMAGES:
            raise JobError(f"only {len(names)} of the job's images are still verified")
        train_names, validation_names = _Split(names, job["seed"])
        for split, split_names in (("train", train_names), ("validation", validation_names)):
            WriteJsonAtomically(folder / f"{split}.json", store.CocoDict(
                [labels[name] for name in split_names], folder))
        train = LoadCocoFile(folder / "train.json", store.classes)
        validation = LoadCocoFile(folder / "validation.json", store.classes)
        _UpdateJob(folder, stage=f"fitting {job['kind']}", progress=0.2,
                   train_images=len(train_names), validation_images=len(validation_names))
        if job["kind"] == MASK_RCNN:
            model = _TrainMaskRcnn(folder, store.classes, job)
        else:
            model = FitColorModel(job["kind"], train, seed=job["seed"])
            model.Save(folder / COLOR_MODEL_FILE_NAME)
        _UpdateJob(folder, stage="scoring on held-out images", progress=0.8)
        metrics, mask_map, seconds = Evaluate(model, validation)
        summary = {"per_class": {name: {"precision": value.precision, "recall": value.recall,
                                        "true_count": value.true_count}
                                 for name, value in metrics.per_class.items()},
                   "missed": metrics.missed, "spurious": metrics.spurious,
                   "mask_map": mask_map.get("mAP"), "seconds_per_image": seconds}
        _UpdateJob(folder, status=DONE, stage="done", progress=1.0, metrics=summary,
                   finished_at=UtcNow())
    except Exception as error:  # noqa: BLE001 - the job records any failure and exits.
        traceback.print_exc()
        message = " ".join(str(error).split()) or type(error).__name__
        _UpdateJob(folder, status=FAILED, stage="failed", error=message, finished_at=UtcNow())


if __name__ == "__main__":
    RunJob(pathlib.Path(sys.argv[1]), sys.argv[2])
