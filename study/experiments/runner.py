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
#: Seconds a Dask ``Client`` may take to connect (its own timeout does not bound a server
#: that starts the handshake and then goes silent).
DASK_CONNECT_SECONDS = 10.0
#: Seconds to wait for a scheduler's first worker.
DASK_WORKER_WAIT_SECONDS = 10.0


def check_dask_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of a ``tcp://HOST:PORT`` address, or a one-line ``ValueError``.

    ``tls://`` needs certificates the command line cannot pass, and other protocols
    (``ucx://``, ``inproc://``) are not used here: both are refused with the fix.
    """
    scheme, separator, rest = address.partition("://")
    if not separator:
        raise ValueError(f"--dask {address!r} is not an address; give tcp://HOST:PORT (a "
                         "`dask scheduler` prints it)")
    if scheme == "tls":
        raise ValueError("--dask tls://... needs TLS certificates, which this command cannot "
                         "pass; give the scheduler's tcp:// address (an SSH tunnel keeps it "
                         "private)")
    if scheme != "tcp":
        raise ValueError(f"--dask: protocol {scheme!r} is not supported; give tcp://HOST:PORT")
    host, _, port = rest.rpartition(":")
    if not host.strip("[]") or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--dask {address!r}: give tcp://HOST:PORT with a host and a port "
                         "from 1 to 65535")
    return host.strip("[]"), int(port)


def dask_client(address: str, connect_seconds: float | None = None,
                worker_seconds: float | None = None) -> Any:
    """A ``distributed.Client`` for ``address`` with at least one worker.

    One-line ``ValueError`` if dask is not installed, nothing answers, the handshake does not
    finish within ``connect_seconds`` (default :data:`DASK_CONNECT_SECONDS`), or no worker
    joins within ``worker_seconds`` (default :data:`DASK_WORKER_WAIT_SECONDS`).
    """
    import threading

    check_dask_address(address)
    connect_seconds = DASK_CONNECT_SECONDS if connect_seconds is None else connect_seconds
    worker_seconds = DASK_WORKER_WAIT_SECONDS if worker_seconds is None else worker_seconds
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--dask needs dask.distributed: pip install 'posecal[dask]'") from None
    outcome: dict[str, Any] = {}

    def connect() -> None:
        try:
            outcome["client"] = Client(address, timeout=5)
        except BaseException as exc:            # handed to the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=connect, daemon=True, name="posecal-dask-connect")
    thread.start()
    thread.join(connect_seconds)
    if thread.is_alive():                       # abandoned: a daemon thread, gone at exit
        raise ValueError(f"the server at {address!r} did not finish a Dask handshake within "
                         f"{connect_seconds:g} s; is it a Dask scheduler?")
    error = outcome.get("error")
    if isinstance(error, OSError | TimeoutError):
        raise ValueError(f"cannot reach the Dask scheduler at {address!r} ({error}); start one "
                         "with `dask scheduler` and point --dask at its address") from None
    if error is not None:
        raise error
    client = outcome["client"]
    try:
        client.wait_for_workers(1, timeout=worker_seconds)
    except TimeoutError:
        client.close()
        raise ValueError(f"the Dask scheduler at {address!r} has no workers (waited "
                         f"{worker_seconds:g} s); start some with `dask worker {address}`"
                         ) from None
    return client


def probe_scheduler(address: str, timeout: float = DASK_PROBE_SECONDS) -> Any:
    """A client of the Dask scheduler at a ``tcp://`` address; fail fast if none answers.

    A scheduler greets every new connection with a framed message: an 8-byte little-endian
    length, then that many bytes. A silent server, an HTTP server or any other service
    either sends nothing within ``timeout`` seconds, a first word that is no plausible
    length, or less than it announced, so it is refused before ``Client`` waits on it (or
    allocates what its bytes claim). Then a client connects (bounded by
    :data:`DASK_CONNECT_SECONDS`) and waits for a worker; it is returned for
    :func:`run_on_dask` (the caller closes it), so a run connects once.
    """
    import socket
    import struct

    host, port = check_dask_address(address)
    fail = (f"no Dask scheduler answered at {address!r} within {timeout:g} s; start one with "
            "`dask scheduler` and point --dask at its address")

    def receive(sock: socket.socket, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = sock.recv(min(n - len(data), 1 << 16))
            if not chunk:
                break
            data += chunk
        return data

    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            head = receive(sock, 8)
            length = struct.unpack("<Q", head)[0] if len(head) == 8 else 0
            if not 0 < length < 1 << 20 or len(receive(sock, length)) < length:
                raise ValueError(fail)
    except TimeoutError:
        raise ValueError(fail) from None
    except OSError as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r} ({exc}); start one "
                         "with `dask scheduler` and point --dask at its address") from None
    return dask_client(address)


def run_on_dask(spec: StudySpec, todo: list[int], seed: int, address: str,
                 finish: Callable[[int, list[dict[str, Any]]], None],
                 client: Any = None) -> None:
    """Trials on a Dask cluster; ``finish`` saves each as it arrives.

    ``client``: a connected client (from :func:`probe_scheduler`; the caller closes it);
    without one, a client of ``address`` is opened and closed here.
    """
    from distributed import as_completed

    own = client is None
    client = dask_client(address) if own else client
    try:
        futures = {client.submit(spec.run, t, seed, pure=False): t for t in todo}
        for future in as_completed(futures):
            finish(futures[future], future.result())
    finally:
        if own:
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
    # tqdm's first bar (even a disabled one) creates a multiprocessing lock, a named semaphore
    # the resource tracker reports as "leaked" when Ctrl-C or the parent stops this worker
    from tqdm import tqdm

    tqdm.set_lock(threading.RLock())

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="posecal-parent-watch").start()


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel pending trials and stop the workers now (running trials are lost, not saved)."""
    processes = list(getattr(pool, "_processes", {}).values())   # no public handle exists
    manager = getattr(pool, "_executor_manager_thread", None)     # shutdown() drops it
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=2)
    _forget_at_exit(manager)


def _forget_at_exit(manager: Any) -> None:
    """Keep the interpreter's exit hook from waking a stopped pool's ``manager`` thread.

    Python 3.11's hook (``concurrent.futures.process._python_exit``) writes to every
    manager's wakeup pipe without the executor's lock, while a manager that is shutting down
    may be closing that pipe (earlier sessions saw about one Ctrl-C test in 20 end in "Bad
    file descriptor", the traceback through ``_python_exit``). The manager was woken by
    ``shutdown`` already; it stays a non-daemon thread, so the
    interpreter still joins it.
    """
    from concurrent.futures import process as futures_process

    wakeups = getattr(futures_process, "_threads_wakeups", None)
    if wakeups is not None and manager is not None:
        wakeups.pop(manager, None)
