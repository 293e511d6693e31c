"""Where trials run: this process, local worker processes, or a Dask cluster.

Each runner calls ``finish(trial, rows)`` as a trial arrives, so the caller saves it at once.
On any exception the local runner drops the pending trials and stops its workers at once;
workers exit when their parent dies.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Any, Protocol


class StudySpec(Protocol):
    """What a study runs: a dataclass that checks its settings and runs one trial."""

    def check(self) -> None:
        """Raise a one-line error for impossible settings."""

    def run(self, trial: int, seed: int) -> list[dict[str, Any]]:
        """Rows of trial ``trial`` of the study with root seed ``seed``."""
        ...

#: Seconds a Dask address may take to greet us before it is refused.
DASK_PROBE_SECONDS = 3.0


def dask_client(address: str) -> Any:
    """A ``distributed.Client`` for ``address`` (one-line errors if it cannot be had)."""
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--dask needs dask.distributed: pip install 'posecal[dask]'") from None
    try:
        return Client(address, timeout=5)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r} ({exc}); start one "
                         "with `dask scheduler` and point --dask at its address") from None


def probe_scheduler(address: str, timeout: float = DASK_PROBE_SECONDS) -> None:
    """Fail fast unless a Dask scheduler answers at a ``tcp://`` address.

    A scheduler greets every new connection with a short framed handshake: an 8-byte
    little-endian message length, then the message. A silent server, an HTTP server or any
    other service either sends nothing within ``timeout`` seconds or a first word that is no
    plausible length, so it is refused before ``Client`` waits on it (or allocates what its
    bytes claim). Other protocols (``tls://``, ``ucx://``) are left to ``Client``.
    """
    import socket
    import struct

    if not address.startswith("tcp://"):
        return
    host, _, port = address[len("tcp://"):].rpartition(":")
    fail = (f"no Dask scheduler answered at {address!r} within {timeout:g} s; start one with "
            "`dask scheduler` and point --dask at its address")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as sock:
            sock.settimeout(timeout)
            head = b""
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
    except TimeoutError:
        raise ValueError(fail) from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r} ({exc}); start one "
                         "with `dask scheduler` and point --dask at its address") from None
    if len(head) < 8 or not 0 < struct.unpack("<Q", head)[0] < 1 << 20:
        raise ValueError(fail)


def run_on_dask(spec: StudySpec, todo: list[int], seed: int, address: str,
                 finish: Callable[[int, list[dict[str, Any]]], None]) -> None:
    """Trials on a Dask cluster; ``finish`` saves each as it arrives."""
    from distributed import as_completed

    client = dask_client(address)
    try:
        futures = {client.submit(spec.run, t, seed, pure=False): t for t in todo}
        for future in as_completed(futures):
            finish(futures[future], future.result())
    finally:
        client.close()


def run_in_processes(spec: StudySpec, todo: list[int], seed: int, workers: int,
                      finish: Callable[[int, list[dict[str, Any]]], None]) -> None:
    """Trials in local worker processes; ``finish`` saves each as it arrives.

    On any exception (Ctrl-C, a failed trial, a dead worker) the pending trials are dropped
    and the workers stopped at once, instead of computing every pending trial first.
    """
    pool = ProcessPoolExecutor(min(workers, len(todo)), mp_context=get_context("spawn"),
                               initializer=_watch_parent, initargs=(os.getpid(),))
    try:
        pending = {pool.submit(spec.run, t, seed): t for t in todo}
        while pending:
            ready, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in ready:
                finish(pending.pop(future), future.result())
    except BaseException:
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def _watch_parent(parent: int, interval: float = 0.5) -> None:
    """Worker initializer: one BLAS thread; exit when the parent is gone (``kill -9``)."""
    import threading

    from sim.threads import limit_blas_threads

    limit_blas_threads(force=True)       # workers, one per core: never oversubscribe

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="posecal-parent-watch").start()


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel pending trials and stop the workers now (running trials are lost, not saved)."""
    processes = list(getattr(pool, "_processes", {}).values())   # no public handle exists
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=2)
