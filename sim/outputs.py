"""One output guard for everything that writes: never overwrite, never mix, never half-write.

- A folder output (:func:`output_folder`) is refused when it exists, is not empty, and does
  not hold this command's own earlier output for the same inputs (recorded in its
  :data:`MARKER` file), unless ``force``. The result is written into a fresh temporary folder
  beside it and renamed into place only when complete, replacing the old folder whole: a
  failed run leaves the old folder as it was, and no stale file of an earlier run stays
  beside new ones.
- Replacing removes only what the guard wrote: the marker lists the entries a run wrote,
  and every other entry of the folder (a user's notes beside the output) is moved into the
  new folder untouched; one that the new output would overwrite makes the run fail in one
  line naming it, with ``force`` too.
- A file output (:func:`output_file`) is refused when it exists, unless ``force``; it is
  written under a temporary name and renamed into place.
- An existing path that is not a regular file (file outputs) or a folder (folder outputs),
  such as a device node, a FIFO or a socket, and a symlink, are refused, with ``force`` too:
  the guard never replaces what it cannot vouch for.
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
    out = Path(path)
    if out.is_symlink():
        raise OutputError(f"{what} {out} is a symbolic link (to {os.readlink(out)}); give the "
                          "real path, the guard does not replace what a link points at")
    return out


def _kind(path: Path) -> str | None:
    """``"file"``, ``"folder"``, another kind's name, or None if ``path`` does not exist."""
    import stat

    try:
        mode = path.lstat().st_mode
    except FileNotFoundError:
        return None
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    for test, name in ((stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
                       (stat.S_ISFIFO, "FIFO"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"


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
    kind = _kind(folder)
    if kind not in (None, "folder"):
        raise OutputError(f"output folder {folder} is a {kind}; choose a folder name")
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
    if isinstance(own, dict) and own.get("command") == command:
        if {key: own.get(key) for key in ("command", "inputs")} == folder_signature(
                command, inputs):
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
    except OSError as exc:
        raise OutputError(f"cannot write the output folder {folder}: {exc.strerror or exc}; "
                          "choose another location") from None
    with folder_lock(folder):
        try:
            staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial",
                                            dir=parent))
        except OSError as exc:
            raise OutputError(f"cannot write the output folder {folder}: "
                              f"{exc.strerror or exc}; choose another location") from None
        yield from _write_folder(folder, parent, staging, command, inputs, recognise)


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:                     # someone else's live process
        return True
    return True


@contextlib.contextmanager
def folder_lock(folder: Path | str) -> Iterator[None]:
    """One writer per output folder: a lock file beside it, holding the writer's pid.

    A second run into the same folder fails in one line (:class:`OutputError`) while the
    first is writing; a lock whose process is gone (a killed run) is taken over, and that
    run's staging folders are removed. The folder's parent must exist.
    """
    folder = Path(folder)
    parent = folder.absolute().parent
    lock = parent / f".{folder.name}.lock"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                holder = int(lock.read_text().strip() or "0")
            except (OSError, ValueError):
                holder = 0
            if holder > 0 and _pid_alive(holder):
                raise OutputError(f"{folder} is being written by another run (process "
                                  f"{holder}); wait for it, or choose another folder") from None
            lock.unlink(missing_ok=True)            # a killed run's lock: take it over
            continue
        with os.fdopen(fd, "w") as handle:
            handle.write(str(os.getpid()))
        break
    else:
        raise OutputError(f"cannot lock {folder} for writing ({lock}); remove it if no run "
                          "is writing there")
    try:
        for stale in parent.glob(f".{folder.name}.*"):   # staging of killed runs
            if stale.is_dir() and stale.suffix in (".partial", ".old"):
                shutil.rmtree(stale, ignore_errors=True)
        yield
    finally:
        lock.unlink(missing_ok=True)


def _write_folder(folder: Path, parent: Path, staging: Path, command: str,
                  inputs: dict[str, Any], recognise: Callable[[Path], bool] | None
                  ) -> Iterator[Path]:
    """The body of :func:`output_folder` once the folder is locked."""
    try:
        yield staging
        written = sorted(entry.name for entry in staging.iterdir())
        foreign = _foreign_entries(folder, written, recognise)
        (staging / MARKER).write_text(json.dumps(
            {**folder_signature(command, inputs), "written": written}, indent=2,
            sort_keys=True) + "\n")
        os.chmod(staging, 0o777 & ~_umask())       # mkdtemp's 0700, as a new folder would be
        if _kind(folder) != "folder":
            os.replace(staging, folder)
        else:
            _swap_keeping(folder, staging, foreign, parent)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _own_entries(folder: Path, recognise: Callable[[Path], bool] | None,
                 written: list[str]) -> set[str]:
    """The entries of an existing output folder that an earlier run of the guard wrote."""
    try:
        record = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        record = None
    if isinstance(record, dict) and isinstance(record.get("written"), list):
        return {str(name) for name in record["written"]} | {MARKER}
    if record is not None or (recognise is not None and recognise(folder)):
        # a marker from before the list, or an output from before markers: what this run
        # writes again is taken as the earlier run's own
        return set(written) | {MARKER}
    return {MARKER}


def _foreign_entries(folder: Path, written: list[str],
                     recognise: Callable[[Path], bool] | None) -> list[str]:
    """The entries of an existing ``folder`` the guard did not write (they are kept).

    Raises
    ------
    OutputError
        One of them has the name of an entry the new output writes.
    """
    if _kind(folder) != "folder":
        return []
    own = _own_entries(folder, recognise, written)
    foreign = sorted(entry.name for entry in folder.iterdir() if entry.name not in own)
    clash = [name for name in foreign if name in written]
    if clash:
        raise OutputError(f"{folder} holds {clash[:3]}, which this command did not write and "
                          "would overwrite; move them away or choose another folder (nothing "
                          "was written)")
    return foreign


def _swap_keeping(folder: Path, staging: Path, foreign: list[str], parent: Path) -> None:
    """Put ``staging`` in ``folder``'s place; the ``foreign`` entries move along untouched.

    The old folder is set aside first; if anything fails, every moved entry goes back and
    the old folder is restored as it was.
    """
    old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=parent))
    aside = old / folder.name
    os.replace(folder, aside)
    moved: list[str] = []
    try:
        for name in foreign:
            os.replace(aside / name, staging / name)
            moved.append(name)
        os.replace(staging, folder)
    except BaseException:
        for name in moved:
            os.replace(staging / name, aside / name)
        os.replace(aside, folder)
        shutil.rmtree(old, ignore_errors=True)
        raise
    shutil.rmtree(old, ignore_errors=True)      # only what the guard wrote is left there


def check_output_file(path: Path | str, force: bool = False,
                      inputs: tuple[Path | str, ...] = ()) -> Path:
    """Refuse an output file that exists (unless ``force``) or cannot be written.

    ``inputs``: the files the command reads; writing over one of them is refused, with
    ``force`` too.
    """
    file = _check_path(path, "the output file")
    target = file.absolute().resolve()
    for given in inputs:
        if Path(given).absolute().resolve() == target:
            raise OutputError(f"output file {file} is one of this command's inputs; write it "
                              "elsewhere")
    kind = _kind(file)
    if kind not in (None, "file"):
        raise OutputError(f"output file {file} is a {kind}; give a file name")
    if file.exists() and not force:
        raise OutputError(f"{file} exists; use another name, or --force to replace it")
    _check_writable(_existing_parent(file), f"the output file {file}")
    return file


@contextlib.contextmanager
def output_file(path: Path | str, force: bool = False,
                inputs: tuple[Path | str, ...] = ()) -> Iterator[Path]:
    """Write a file output safely: yields a temporary path, renamed into place on success.

    The temporary name keeps the file's suffix (writers that choose a format by suffix
    still work). ``inputs`` as in :func:`check_output_file`.
    """
    file = check_output_file(path, force, inputs)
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
        os.chmod(staging, 0o666 & ~_umask())       # mkstemp's 0600, as a new file would be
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
