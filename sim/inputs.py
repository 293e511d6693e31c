"""What a command reads must be a regular file of a sane size, checked before reading it.

A FIFO or a device (``/dev/zero``) would block or be read until memory runs out, and a
file of gigabytes where a few kilobytes are expected is a mistake: both are refused in one
line naming the file, before a byte is read. Symbolic links to regular files are fine.
"""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import DataSetError, InputError

#: Size limits by kind of input (bytes), documented in the README's bad-input section.
MAX_TABLE_BYTES = 500 * 2**20          # a CSV table: a million poses is about 150 MB
MAX_JSON_BYTES = 16 * 2**20            # robot.json, truth.json
MAX_ROBOT_BYTES = 64 * 2**20           # a URDF or MJCF file (meshes are separate files)
MAX_BLOCKS_BYTES = 4 * 2**30           # a blocks .npy
#: Largest seed, in a file or on the command line (numpy takes more; this size is a typo).
MAX_SEED = 2**63 - 1


def input_file(path: Path | str, what: str, max_bytes: int) -> Path:
    """``path`` if it is a regular file of at most ``max_bytes``; else a one-line error.

    Raises
    ------
    FileNotFoundError
        No such file.
    InputError
        Not a regular file (a folder, device, FIFO or socket), or larger than ``max_bytes``.
    """
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path} not found") from None
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        kind = ("folder" if stat.S_ISDIR(info.st_mode) else
                "character device" if stat.S_ISCHR(info.st_mode) else
                "block device" if stat.S_ISBLK(info.st_mode) else
                "FIFO" if stat.S_ISFIFO(info.st_mode) else
                "socket" if stat.S_ISSOCK(info.st_mode) else "special file")
        raise InputError(f"{what} {path} is a {kind}, not a regular file; give a file")
    if info.st_size > max_bytes:
        raise InputError(f"{what} {path} is {info.st_size / 2**20:,.0f} MB, more than the "
                         f"{max_bytes / 2**20:,.0f} MB such a file can be; check the path")
    return path


def farther_than(vector: Any, limit: float) -> bool:
    """Whether a finite ``vector`` (any shape) is longer than ``limit``, without overflow.

    ``numpy.linalg.norm`` of ``[1e200, 0, 0]`` overflows with a RuntimeWarning on stderr; the
    largest component decides first.
    """
    values = np.abs(np.asarray(vector, dtype=float))
    return bool(values.max(initial=0.0) > limit or np.sqrt(np.sum(values ** 2)) > limit)


def read_json(path: Path, what: str) -> Any:
    """The object of a JSON file, or a one-line :class:`~sim.errors.DataSetError` naming it.

    At most :data:`MAX_JSON_BYTES`; ``what`` names the file in errors ("truth file").
    """
    import json

    try:
        return json.loads(input_file(path, what, MAX_JSON_BYTES).read_text())
    except OSError as exc:
        raise DataSetError(f"{path}: cannot be read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataSetError(f"{path}: not valid JSON ({exc})") from None
