"""BLAS threads: one per process by default, set once, inside the library.

The harness's hot loops work on small matrices (18 x 18 spectra, a few hundred poses). On a
loaded 2-core machine OpenBLAS's own threads made them 2-15x slower than one thread (the
relaxation's Newton step: 12 ms against 1.6 ms), and Monte-Carlo workers, one per core,
would each start more. So the first hot call limits every BLAS library loaded in the process
to :data:`DEFAULT_BLAS_THREADS` (threadpoolctl); ``POSECAL_BLAS_THREADS`` overrides it (a
number, or ``"none"`` to leave BLAS alone).
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)

DEFAULT_BLAS_THREADS = 1
ENVIRONMENT_VARIABLE = "POSECAL_BLAS_THREADS"
_applied: int | None = None


def blas_threads() -> int | None:
    """The BLAS thread count the library sets (None: it leaves BLAS alone)."""
    text = os.environ.get(ENVIRONMENT_VARIABLE, "").strip().lower()
    if not text:
        return DEFAULT_BLAS_THREADS
    if text == "none":
        return None
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"{ENVIRONMENT_VARIABLE}={text!r} is neither a thread count nor "
                         "'none'; unset it for one thread per process") from None
    if value < 1:
        raise ValueError(f"{ENVIRONMENT_VARIABLE}={value} must be >= 1 (or 'none')")
    return value


def limit_blas_threads(force: bool = False) -> int | None:
    """Apply :func:`blas_threads` to every BLAS library loaded (once per process).

    Parameters
    ----------
    force : bool
        Apply again (e.g. after a library that loads its own BLAS was imported).

    Returns
    -------
    int or None
        The limit in force.
    """
    global _applied
    wanted = blas_threads()
    if wanted is None or (_applied == wanted and not force):
        return wanted
    import scipy.linalg  # noqa: F401 (load scipy's BLAS too, so the limit reaches it)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=wanted, user_api="blas")
    _applied = wanted
    log.debug("BLAS limited to %d thread(s) per process", wanted)
    return wanted
