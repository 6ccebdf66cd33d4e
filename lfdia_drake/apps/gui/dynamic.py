"""Dynamic map updates off the frame loop.

The HAP map's dynamic update (thesis Section 3.3: re-check the mapped
configurations against a moved object) takes about a second for the
1,400-pose task space, far longer than a 33 ms frame. :class:`MapUpdater`
runs it on one worker thread: the frame loop submits the latest pose of
each moved object (older pending poses of the same object are replaced)
and picks up the new status when it is ready, so the view keeps its rate
and redraws as soon as the map has caught up. Only the worker touches the
map while an update runs.
"""

from __future__ import annotations

import threading

import numpy as np


class MapUpdater:
    """One background thread applying ``hap_map.set_dynamic_object`` to the latest object poses."""

    def __init__(self, hap_map):
        self.map = hap_map
        self._pending: dict = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = False
        self._result = None  # (status copy, changed count, error)
        self.busy = False
        self._thread = threading.Thread(target=self._run, name="lfdia-map-updater", daemon=True)
        self._thread.start()

    def submit(self, obj) -> None:
        """Queue ``obj`` (a DynamicObject); replaces a pending pose of the same object."""
        with self._lock:
            self._pending[obj.name] = obj
        self._wake.set()

    def poll(self):
        """``(status (N,), n_changed, error)`` of the last finished update, once; else None."""
        with self._lock:
            result, self._result = self._result, None
        return result

    def idle(self) -> bool:
        with self._lock:
            return not self._pending and not self.busy and self._result is None

    def _run(self) -> None:
        while True:
            self._wake.wait()
            if self._stop:
                return
            with self._lock:
                if self._stop:
                    return
                jobs, self._pending = self._pending, {}
                self._wake.clear()
                self.busy = bool(jobs)
            changed, error = 0, None
            for obj in jobs.values():
                try:
                    changed += len(self.map.set_dynamic_object(obj))
                except Exception as exc:  # reported to the frame loop, which shows it
                    error = exc
            with self._lock:
                if jobs:
                    self._result = (np.array(self.map.status, copy=True), changed, error)
                self.busy = False

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker (after the update it runs, at most ``timeout_s``; it is a daemon thread).

        Without the lock: the frame loop takes it 30 times a second, and a Ctrl-C that lands between a
        ``with`` statement's acquire and its block leaves it held (CPython's with statement is not atomic
        against signals), which would hang the shutdown the Ctrl-C asked for. A flag written alone needs no
        lock; the worker reads it under the lock or after waking."""
        self._stop = True
        self._wake.set()
        self._thread.join(timeout=timeout_s)
