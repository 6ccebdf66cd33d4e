"""Where the tasks of a HAP build run: this process, a local process pool or a Dask cluster.

An executor has ``map(fn, shared, args_list, progress=None) -> list`` that
returns ``[fn(shared, *args) for args in args_list]`` in order; ``shared``
is sent to each worker once where the backend allows (Dask scatters it).
``progress(done, total)`` is called as tasks finish. Ctrl-C cancels the
pending tasks and re-raises. The functions run are those of :mod:`.worker`,
so the maps are identical whichever executor ran them.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys
import threading
import time

from lfdia_drake.common.errors import InputError, LfdiaError


class SerialExecutor:
    """Run every task in this process (the default; no start-up cost)."""

    workers = 1

    def map(self, fn, shared, args_list, progress=None):
        out = []
        for i, args in enumerate(args_list):
            out.append(fn(shared, *args))
            if progress:
                progress(i + 1, len(args_list))
        return out

    def close(self):
        pass


class ProcessPoolHapExecutor:
    """A local pool of ``workers`` processes, started at the first ``map``.

    ``mp_context`` "fork" (the default on Linux while this process runs a
    single thread) lets workers inherit the collision model this process
    has already built; "forkserver" and "spawn" workers import pydrake and
    build it themselves (about 0.5 s each, once).
    """

    def __init__(self, workers: int | None = None, *, mp_context: str | None = None):
        workers = (os.cpu_count() or 1) if workers is None else workers
        if not isinstance(workers, int) or workers < 1:
            raise InputError(f"workers = {workers!r}: must be an integer >= 1")
        if mp_context is None:
            fork_ok = "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
            mp_context = "fork" if fork_ok else "forkserver"
        self.workers = workers
        self.mp_context = mp_context
        self._pool = None

    def map(self, fn, shared, args_list, progress=None):
        if self._pool is None:
            ctx = multiprocessing.get_context(self.mp_context)
            # PR_SET_PDEATHSIG fires when the forking *thread* ends: only safe when the main thread forks
            deathsig = self.mp_context != "fork" or threading.current_thread() is threading.main_thread()
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                                initializer=die_with_parent, initargs=(deathsig,))
        futures = {self._pool.submit(fn, shared, *args): i for i, args in enumerate(args_list)}
        return _gather(futures, len(args_list), progress)

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: How often a worker looks whether its parent is still there, s.
PARENT_POLL_S = 0.5


def die_with_parent(deathsig: bool = True) -> None:
    """Worker initializer: end this worker when the process that started it ends, however it ends.

    A SIGKILLed or SIGTERMed ``lfdia hap`` would otherwise leave its workers
    under init, each holding its memory and the caller's pipes. On Linux
    the kernel sends SIGKILL when the parent goes (``prctl(PR_SET_PDEATHSIG)``,
    if ``deathsig``); everywhere a daemon thread polls the parent pid every
    :data:`PARENT_POLL_S` and exits when it changed (re-parented).
    """
    parent = os.getppid()
    if deathsig and sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass  # the watchdog below still ends the worker
    if os.getppid() != parent or parent == 1:  # the parent went before the signal was armed
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="lfdia-parent-watchdog", daemon=True).start()


def _gather(futures, n, progress):
    out = [None] * n
    try:
        for done, f in enumerate(cf.as_completed(futures), start=1):
            out[futures[f]] = f.result()
            if progress:
                progress(done, n)
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    return out


class DaskHapExecutor:
    """Tasks on a Dask distributed cluster.

    Parameters
    ----------
    address : str, optional
        Scheduler address, e.g. ``tcp://127.0.0.1:8786``.
    client : distributed.Client, optional
        An existing client (e.g. on a ``LocalCluster``); one of the two.

    The workers need lfdia-drake installed (same version): the tasks import
    it there.
    """

    def __init__(self, address: str | None = None, *, client=None, timeout_s: float = 5.0):
        try:
            from distributed import Client
        except ImportError:
            raise LfdiaError("the Dask scheduler path needs the 'distributed' package: "
                             "pip install 'lfdia-drake[dask]' (or 'distributed')") from None
        if (address is None) == (client is None):
            raise InputError("DaskHapExecutor needs exactly one of address= and client=")
        self._own = client is None
        if client is None:
            try:
                client = Client(address, timeout=timeout_s)
            except (OSError, TimeoutError) as exc:
                raise LfdiaError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None
        self.client = client
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def map(self, fn, shared, args_list, progress=None):
        from distributed import as_completed

        # unique key per call: a content-hashed key is shared with the previous call's
        # scatter, which the scheduler may release while this call uses it
        handle = self.client.scatter(shared, broadcast=True, hash=False)
        futures = [self.client.submit(fn, handle, *args, pure=False) for args in args_list]
        index = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(futures)
        try:
            for done, f in enumerate(as_completed(futures), start=1):
                out[index[f.key]] = f.result()
                if progress:
                    progress(done, len(futures))
        except BaseException:
            self.client.cancel(futures)
            raise
        return out

    def close(self):
        if self._own:
            self.client.close()


#: Below this many task-space poses a map is built in this process: on chapter3_wall (1,400 poses) a
#: pool of two cost 1.5-1.7x the CPU (each worker rebuilds the graph and its segment cache, prunes
#: only against its own runs, and the problem is pickled per task) and took longer by the wall clock;
#: on an 8,645-pose grid the pool cost 1.06x and halves the wall time on 2 cores.
POOL_MIN_POSES = 4000


def default_workers(n_poses: int) -> int:
    """Worker processes for a map of ``n_poses`` task-space poses: 1 (this process) below
    :data:`POOL_MIN_POSES`, else one per core."""
    return 1 if n_poses < POOL_MIN_POSES else (os.cpu_count() or 1)


def make_executor(*, workers: int | None = None, scheduler: str | None = None):
    """The executor for command-line options: Dask if ``scheduler``, a pool if
    ``workers`` > 1, else this process."""
    if scheduler:
        return DaskHapExecutor(scheduler)
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise InputError(f"--workers {workers!r}: must be an integer >= 1 (1 runs in this process)")
    if workers is not None and workers > 1:
        return ProcessPoolHapExecutor(workers)
    return SerialExecutor()
