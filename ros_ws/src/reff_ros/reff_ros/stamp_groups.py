"""Messages gathered by header stamp until each stamp has every part a node needs."""

from collections.abc import Hashable, Iterable
import math
import time


class StampGroups:
    """The parts (one message each) that arrived for each stamp, oldest stamps first.

    A stamp's group is complete when it holds every part of ``needed``. Taking a group
    forgets it and every older one: the streams have moved past those stamps, so they
    can never complete; which they were is returned for the node to count.

    A group's age counts the time the node was running: see :meth:`expire`.
    """

    def __init__(self, needed: Iterable[Hashable]) -> None:
        self.needed = frozenset(needed)
        self._groups: dict[int, dict] = {}
        self._aged: dict[int, float] = {}  # when each group's age was last brought up to date
        self._age: dict[int, float] = {}

    def __len__(self) -> int:
        return len(self._groups)

    def __contains__(self, stamp: int) -> bool:
        return stamp in self._groups

    def add(self, stamp: int, part: Hashable, message: object) -> bool:
        """Store ``message`` as ``part`` of ``stamp``'s group; return whether it is complete."""
        group = self._groups.get(stamp)
        if group is None:
            group = self._groups[stamp] = {}
            self._aged[stamp] = time.monotonic()
            self._age[stamp] = 0.0
        group[part] = message
        return self.needed <= group.keys()

    def is_complete(self, stamp: int) -> bool:
        """Return whether ``stamp`` has a group holding every needed part."""
        group = self._groups.get(stamp)
        return group is not None and self.needed <= group.keys()

    def take(self, stamp: int) -> tuple[dict, list[tuple[int, bool]]]:
        """Remove and return ``stamp``'s group, and (stamp, complete) for each older one dropped.

        An older group can be complete: the node was still waiting for something besides its
        parts (its step record).
        """
        group = self._groups.pop(stamp)
        self._forget(stamp)
        return group, self._drop([s for s in self._groups if s < stamp])

    def expire(self, timeout: float, max_step: float = math.inf) -> list[tuple[int, bool]]:
        """Drop the groups older than ``timeout`` s; return (stamp, complete) for each.

        A complete group still pending waits for something besides its parts (the node's
        step record).

        A group ages from the arrival of its first part, by the time since the previous
        call but at most ``max_step`` per call. The node calls this from a timer: a call
        that comes late means the node was not running (a starved process, a long
        callback), and the missing parts may be waiting in its queue, untaken; a late
        call ages groups by ``max_step`` only, and the parts then come in.
        """
        now = time.monotonic()
        for s, aged in self._aged.items():
            self._age[s] += min(now - aged, max_step)
            self._aged[s] = now
        return self._drop([s for s, age in self._age.items() if age > timeout])

    def clear(self) -> int:
        """Drop every group; return how many there were."""
        count = len(self._groups)
        self._groups.clear()
        self._aged.clear()
        self._age.clear()
        return count

    def _drop(self, stamps: list[int]) -> list[tuple[int, bool]]:
        dropped = [(s, self.is_complete(s)) for s in stamps]
        for s in stamps:
            del self._groups[s]
            self._forget(s)
        return dropped

    def _forget(self, stamp: int) -> None:
        del self._aged[stamp]
        del self._age[stamp]

    def oldest(self) -> int | None:
        """Return the oldest stamp with a group, or None."""
        return min(self._groups, default=None)
