"""One line before numba compiles this project's kernels, so a cold cache is not a silent minute.

The kernels (:mod:`.exact_distance_fast`, :mod:`.sphere_search`,
:mod:`.exact_field`) are ``@njit(cache=True)``: the first run after an
install compiles them (about a minute on a 2-core machine, longer under
load) and every later run loads them from numba's cache. numba announces
each real compilation -- never a cache hit -- as a ``numba:compile`` event
(numba's Event API); the first one for a kernel of this package prints
:data:`MESSAGE` once per process (issue 24).
"""

from __future__ import annotations

from numba.core import event

MESSAGE = "compiling the distance kernels once (about a minute; cached afterwards)"
_PACKAGE = "lfdia_drake."


class _FirstCompile(event.Listener):
    def __init__(self):
        self.told = False

    def on_start(self, ev) -> None:
        if self.told:
            return
        dispatcher = (ev.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if not module.startswith(_PACKAGE):
            return
        self.told = True
        from lfdia_drake.common import progress

        progress.notice(MESSAGE)

    def on_end(self, ev) -> None:
        pass


_listener = None


def install() -> None:
    """Register the listener (once per process; later calls do nothing)."""
    global _listener
    if _listener is None:
        _listener = _FirstCompile()
        event.register("numba:compile", _listener)
