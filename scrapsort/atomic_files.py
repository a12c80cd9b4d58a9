"""Files written whole or not at all: a temporary file in the same folder, synced, renamed."""

import contextlib
import os
import pathlib
import tempfile


@contextlib.contextmanager
def OpenAtomically(path: pathlib.Path, mode: str = "wb", **open_arguments):
    """A stream to a temporary file beside ``path``; on a clean exit it is synced and renamed
    onto ``path``, on an error removed, so ``path`` holds the old file or the whole new one."""
    path = pathlib.Path(path)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(descriptor, mode, **open_arguments) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        pathlib.Path(temporary).unlink(missing_ok=True)
        raise


def SaveTorchAtomically(path: pathlib.Path, payload: dict) -> None:
    """``torch.save`` of ``payload`` to ``path``; a crash leaves the old file or none."""
    import torch

    with OpenAtomically(path) as stream:
        torch.save(payload, stream)


def LoadTorchPayload(path: pathlib.Path, *, file_format: str, version: int, what: str,
                     error_type: type[Exception]) -> dict:
    """A dict saved by ``SaveTorchAtomically`` with this format and version.

    Raises ``error_type`` with one line naming the file when it is missing, unreadable or of
    another kind; ``what`` names the kind ("Mask R-CNN checkpoint").
    """
    import torch

    path = pathlib.Path(path)
    if not path.is_file():
        raise error_type(f"{path}: {what} file is missing")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - torch raises assorted types on bad files.
        raise error_type(f"{path}: corrupt or unreadable {what} "
                         f"({type(error).__name__})") from None
    if (not isinstance(payload, dict) or payload.get("format") != file_format
            or payload.get("version") != version):
        raise error_type(f"{path}: not a scrapsort {what} of version {version}")
    return payload


def SaveFigureAtomically(figure, path: pathlib.Path, dpi: int = 100) -> None:
    """Saves and closes a matplotlib figure as a PNG; a crash leaves the old file or none."""
    import matplotlib.pyplot as plt

    path = pathlib.Path(path)
    temporary = path.with_name(f".{path.stem}.partial.png")
    figure.savefig(temporary, dpi=dpi)
    plt.close(figure)
    os.replace(temporary, path)


def WriteCsvAtomically(path: pathlib.Path, fieldnames, rows: list[dict]) -> None:
    """Writes ``rows`` (dicts; missing fields left empty) as a CSV with a header."""
    import csv

    with OpenAtomically(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=fieldnames)
        writer.writeheader()
        writer.writerows(rows)
