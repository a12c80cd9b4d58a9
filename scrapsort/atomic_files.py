"""Files written whole or not at all: a temporary file in the same folder, synced, renamed."""

import os
import pathlib
import tempfile

import torch


def SaveTorchAtomically(path: pathlib.Path, payload: dict) -> None:
    """``torch.save`` of ``payload`` to ``path``; a crash leaves the old file or none."""
    path = pathlib.Path(path)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(descriptor, "wb") as stream:
            torch.save(payload, stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        pathlib.Path(temporary).unlink(missing_ok=True)
        raise
