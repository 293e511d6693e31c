"""The env kernels work with the package folder and HOME read-only (a system install).

numba raised "cannot cache function '_cholesky': no locator available" there. The test
copies the packages into a folder, makes it and HOME read-only, drops root's power to
write anyway (``setpriv``), and calls a compiled kernel in a fresh process.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNPRIVILEGED = ["setpriv", "--inh-caps=-all",
                "--bounding-set=-dac_override,-dac_read_search,-fowner", "--"]
CALL = ("import numpy as np; from study.env.kernels import spectrum_summary; "
        "import study.env.numba_cache as c; "
        "lam, rank = spectrum_summary(np.diag([1.0, 2, 3]), 1e-9, -3.0, 3.0, np.zeros(3)); "
        "print(c.CACHE, rank)")



def _read_only(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        mode = p.lstat().st_mode
        if not stat.S_ISLNK(mode):
            p.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _run(tmp_path: Path, tmpdir: Path) -> subprocess.CompletedProcess:
    env = {"PATH": os.environ["PATH"], "HOME": str(tmp_path / "home"),
           "PYTHONPATH": str(tmp_path / "pkg"), "TMPDIR": str(tmpdir),
           "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([*UNPRIVILEGED, sys.executable, "-c", CALL], env=env,
                          capture_output=True, text=True, timeout=300, cwd=tmpdir)


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None,
                    reason="needs root and setpriv to make root honour modes")
def test_kernels_compile_and_cache_with_the_package_and_home_read_only(tmp_path):
    for package in ("sim", "study"):
        shutil.copytree(ROOT / package, tmp_path / "pkg" / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "home").mkdir()
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    _read_only(tmp_path / "pkg")
    _read_only(tmp_path / "home")
    try:
        first = _run(tmp_path, scratch)
        assert first.returncode == 0, first.stderr[-1500:]
        assert first.stdout.split() == ["True", "3"], first.stdout
        cache = scratch / f"posecal-numba-{os.getuid()}"
        assert stat.S_IMODE(cache.stat().st_mode) == 0o700
        assert list(cache.rglob("*.nbi")), "numba wrote no cache index"
    finally:
        for p in [tmp_path, *tmp_path.rglob("*")]:
            if not p.is_symlink():
                p.chmod(p.stat().st_mode | stat.S_IWUSR)


def test_a_shared_or_foreign_temporary_folder_is_not_used(tmp_path, monkeypatch, caplog):
    """numba's cache holds pickles: a folder others can write is never taken; with no other
    place the kernels compile without a cache (one warning), instead of failing."""
    from study.env import numba_cache

    shared = tmp_path / f"posecal-numba-{os.getuid()}"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")          # unset for choose_cache, restored after
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(numba_cache.tempfile, "gettempdir", lambda: str(tmp_path))
    real_can_write = numba_cache._can_write
    monkeypatch.setattr(numba_cache, "_can_write",     # package and user cache read-only
                        lambda folder: folder.parent == tmp_path and real_can_write(folder))
    with caplog.at_level("WARNING", logger="study.env.numba_cache"):
        assert numba_cache.choose_cache(tmp_path / "pkg" / "__pycache__") is False
    assert not os.environ["NUMBA_CACHE_DIR"]
    assert "no writable folder for numba's cache" in caplog.text
    shared.chmod(0o700)                                 # this user's own: taken
    try:
        assert numba_cache.choose_cache(tmp_path / "pkg" / "__pycache__") is True
        assert os.environ["NUMBA_CACHE_DIR"] == str(shared)
    finally:
        monkeypatch.undo()
        numba_cache.numba.core.config.reload_config()
