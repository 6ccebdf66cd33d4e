"""A memo of a pure function's last few results, for the LeafSystems' per-step work.

Not state: what it returns depends only on the key, so which entries it
keeps changes the cost of a step, never its result.
"""

from __future__ import annotations


class BoundedMemo:
    """Results by key, at most ``size`` of them; the least recently used is dropped first."""

    def __init__(self, size: int):
        self.size = int(size)
        self._entries = {}  # key -> value, least recently used first

    def get(self, key, make):
        """The value remembered for ``key``, or ``make()`` remembered for it."""
        value = self._entries.pop(key, None)
        if value is None:
            value = make()
            if len(self._entries) >= self.size:
                del self._entries[next(iter(self._entries))]
        self._entries[key] = value
        return value
