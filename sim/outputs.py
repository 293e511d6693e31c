"""One output guard for everything that writes: never overwrite, never mix, never half-write.

- A folder output (:func:`output_folder`) is refused when it exists, is not empty, and does
  not hold this command's own earlier output for the same inputs (recorded in its
  :data:`MARKER` file), unless ``force``. The result is written into a fresh temporary folder
  beside it and renamed into place only when complete, replacing the old folder whole: a
  failed run leaves the old folder as it was, and no stale file of an earlier run stays
  beside new ones.
- A file output (:func:`output_file`) is refused when it exists, unless ``force``; it is
  written under a temporary name and renamed into place.
- Both check, before any computing, that the path is usable (not empty, not the other kind,
  the parent writable), so a run fails in milliseconds, not after its work.

Every refusal is an :class:`OutputError` with a one-line message naming the path and the fix.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from sim.errors import InputError

#: File inside every folder output: which command wrote it, from which inputs.
MARKER = ".posecal-output.json"


class OutputError(InputError):
    """An output path that cannot or must not be written (one-line message)."""


def _check_path(path: Path | str, what: str) -> Path:
    if not str(path).strip():
        raise OutputError(f"{what} is empty; give a folder or file name")
    return Path(path)


def _check_writable(parent: Path, what: str) -> None:
    if not parent.exists():
        return                                      # created later, if its own parent allows
    if not parent.is_dir():
        raise OutputError(f"cannot write {what}: {parent} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write {what} into {parent}: {exc.strerror or exc}; choose "
                          "another location") from None


def _existing_parent(path: Path) -> Path:
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def folder_signature(command: str, inputs: dict[str, Any]) -> dict[str, Any]:
    """The marker contents of ``command`` run with ``inputs`` (JSON-ready)."""
    return json.loads(json.dumps({"command": command, "inputs": inputs}, sort_keys=True,
                                 default=str))


def check_output_folder(path: Path | str, command: str, inputs: dict[str, Any],
                        force: bool = False,
                        recognise: Callable[[Path], bool] | None = None) -> Path:
    """Refuse an output folder that must not be written, before any work (see the module).

    Parameters
    ----------
    path : path
        The output folder.
    command : str
        The writing command's name (``"simulate"``, ``"reproduce"`` ...).
    inputs : dict
        Everything the output depends on; an existing folder with the same marker is this
        command's own earlier output and may be replaced.
    force : bool
        Replace whatever is there.
    recognise : callable, optional
        ``recognise(folder) -> bool`` for this command's own output written before markers
        existed (it may be replaced too).

    Returns
    -------
    Path

    Raises
    ------
    OutputError
    """
    folder = _check_path(path, "the output folder")
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"output folder {folder} is a file; choose a folder name")
    _check_writable(_existing_parent(folder), f"the output folder {folder}")
    if force or not folder.exists() or not any(folder.iterdir()):
        return folder
    marker = folder / MARKER
    own = None
    if marker.is_file():
        try:
            own = json.loads(marker.read_text())
        except (OSError, ValueError):
            own = None
    if own is not None and own.get("command") == command:
        if own == folder_signature(command, inputs):
            return folder
        raise OutputError(f"{folder} holds {command} output of other inputs; use another "
                          "folder, or --force to replace it")
    if own is None and recognise is not None and recognise(folder):
        return folder
    raise OutputError(f"{folder} exists and is not empty (and is not this command's own "
                      "output); use another folder, or --force to replace it")


@contextlib.contextmanager
def output_folder(path: Path | str, command: str, inputs: dict[str, Any],
                  force: bool = False,
                  recognise: Callable[[Path], bool] | None = None) -> Iterator[Path]:
    """Write a folder output safely: yields a temporary folder, moved into place on success.

    See :func:`check_output_folder` for the parameters and what is refused. On an exception
    inside the block the temporary folder is removed and ``path`` is left as it was.
    """
    folder = check_output_folder(path, command, inputs, force, recognise)
    parent = folder.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial",
                                        dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write the output folder {folder}: {exc.strerror or exc}; "
                          "choose another location") from None
    try:
        yield staging
        (staging / MARKER).write_text(json.dumps(folder_signature(command, inputs),
                                                 indent=2, sort_keys=True) + "\n")
        old = None
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=parent))
            os.replace(folder, old / folder.name)
        os.replace(staging, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def check_output_file(path: Path | str, force: bool = False) -> Path:
    """Refuse an output file that exists (unless ``force``) or cannot be written."""
    file = _check_path(path, "the output file")
    if file.is_dir():
        raise OutputError(f"output file {file} is a folder; give a file name")
    if file.exists() and not force:
        raise OutputError(f"{file} exists; use another name, or --force to replace it")
    _check_writable(_existing_parent(file), f"the output file {file}")
    return file


@contextlib.contextmanager
def output_file(path: Path | str, force: bool = False) -> Iterator[Path]:
    """Write a file output safely: yields a temporary path, renamed into place on success.

    The temporary name keeps the file's suffix (writers that choose a format by suffix
    still work).
    """
    file = check_output_file(path, force)
    parent = file.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{file.stem}.", suffix=f".partial{file.suffix}",
                                    dir=parent)
    except OSError as exc:
        raise OutputError(f"cannot write {file}: {exc.strerror or exc}; choose another "
                          "location") from None
    os.close(fd)
    staging = Path(name)
    try:
        yield staging
        os.replace(staging, file)
    except BaseException:
        staging.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def replaced_atomically(path: Path | str) -> Iterator[Path]:
    """Rewrite a file of a folder this command owns: temporary name, then renamed in place.

    For files a command legitimately replaces on every run (the tables of a resumable
    Monte-Carlo folder): a reader or a crash never sees half a file.
    """
    with output_file(path, force=True) as staging:
        yield staging
