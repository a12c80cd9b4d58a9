"""Run folders of the trainers: a folder resumes only the run it was made for."""

import hashlib
import json
import pathlib

from scrapsort.errors import UserInputError


def OpenRunFolder(out: pathlib.Path, arguments: dict, status_file: str, what: str) -> pathlib.Path:
    """Creates ``out`` or checks that it holds a run of these ``arguments``.

    Returns the path of the run's status file. Raises UserInputError when the folder holds a
    run of other arguments, or is not empty and holds no run; ``what`` names the kind of run
    ("Mask R-CNN training run").
    """
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    status_path = out / status_file
    if status_path.is_file():
        previous = json.loads(status_path.read_text())
        if previous.get("arguments") != arguments:
            raise UserInputError(f"{out} holds a {what} with other arguments "
                                 f"({previous.get('arguments')}); choose another --out")
    elif any(out.iterdir()):
        raise UserInputError(f"{out} is not empty and holds no {what}")
    return status_path


def FileDigest(path: pathlib.Path, what: str) -> str:
    """A short SHA-256 of a file (``what`` names it in the error if it cannot be read)."""
    try:
        return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()[:20]
    except OSError as error:
        raise UserInputError(f"cannot read {what} {path}: {error.strerror}") from None


def InitCheckpointDigest(path: pathlib.Path) -> str:
    """A short SHA-256 of the ``--init`` checkpoint a run starts from, recorded in the run's
    arguments so that a resume from another starting point is refused."""
    return FileDigest(path, "--init checkpoint")
