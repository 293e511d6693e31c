"""Where numba keeps the env kernels' compiled code, when the usual places are read-only.

numba caches next to the source (``__pycache__``) or, failing that, in the user's cache
(``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``). With the package folder and HOME both
read-only (a system install, a container) a ``cache=True`` function fails on its first call
("cannot cache function: no locator available"). Then this module points ``NUMBA_CACHE_DIR``
at a private folder of this user's under the temporary folder (created 0700; one that exists
is used only if this user owns it and nobody else can write it, since numba's cache holds
pickles), and when nothing at all is writable the kernels compile without a cache.

Import it before any ``numba.njit(cache=CACHE)`` decorator runs: the cache location is
chosen when a function is decorated.
"""

from __future__ import annotations

import logging
import os
import stat
import tempfile
from pathlib import Path

import numba

log = logging.getLogger(__name__)


def _can_write(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (made if missing); root honours RO too."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def _private_folder(folder: Path) -> bool:
    """Whether ``folder`` is (or now is) this user's own, writable by nobody else."""
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
    except OSError:
        return False
    return (stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
            and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and _can_write(folder))


def choose_cache(package_cache: Path) -> bool:
    """Make sure numba has a writable cache; return whether caching is possible at all.

    Parameters
    ----------
    package_cache : Path
        The ``__pycache__`` folder next to the compiled module.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"
    if _can_write(package_cache) or (user.is_absolute() and _can_write(user)):
        return True
    folder = Path(tempfile.gettempdir()) / f"posecal-numba-{os.getuid()}"
    if _private_folder(folder):
        os.environ["NUMBA_CACHE_DIR"] = str(folder)
        numba.core.config.reload_config()
        log.info("package folder and %s are read-only: numba caches in %s", user, folder)
        return True
    log.warning("no writable folder for numba's cache (package, %s, temporary folder): the "
                "env kernels compile in every process (about 3 s)", user)
    return False


#: ``cache=`` for the kernels' ``numba.njit``.
CACHE = choose_cache(Path(__file__).parent / "__pycache__")
