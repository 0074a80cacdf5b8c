"""Messages gathered by header stamp until each stamp has every part a node needs."""

from collections.abc import Hashable, Iterable
import time


class StampGroups:
    """The parts (one message each) that arrived for each stamp, oldest stamps first.

    A stamp's group is complete when it holds every part of ``needed``. Taking a group
    forgets it and every older one: the streams have moved past those stamps, so they
    can never complete; how many there were is returned for the node to count.
    """

    def __init__(self, needed: Iterable[Hashable]) -> None:
        self.needed = frozenset(needed)
        self._groups: dict[int, dict] = {}
        self._arrived: dict[int, float] = {}

    def __len__(self) -> int:
        return len(self._groups)

    def __contains__(self, stamp: int) -> bool:
        return stamp in self._groups

    def add(self, stamp: int, part: Hashable, message: object) -> bool:
        """Store ``message`` as ``part`` of ``stamp``'s group; return whether it is complete."""
        group = self._groups.get(stamp)
        if group is None:
            group = self._groups[stamp] = {}
            self._arrived[stamp] = time.monotonic()
        group[part] = message
        return self.needed <= group.keys()

    def is_complete(self, stamp: int) -> bool:
        """Return whether ``stamp`` has a group holding every needed part."""
        group = self._groups.get(stamp)
        return group is not None and self.needed <= group.keys()

    def take(self, stamp: int) -> tuple[dict, int]:
        """Remove and return ``stamp``'s group, and how many older groups were dropped."""
        group = self._groups.pop(stamp)
        del self._arrived[stamp]
        older = [s for s in self._groups if s < stamp]
        for s in older:
            del self._groups[s]
            del self._arrived[s]
        return group, len(older)

    def expire(self, timeout: float) -> list[int]:
        """Drop the groups whose first part arrived more than ``timeout`` s ago; their stamps."""
        now = time.monotonic()
        stale = [s for s, arrived in self._arrived.items() if now - arrived > timeout]
        for s in stale:
            del self._groups[s]
            del self._arrived[s]
        return stale

    def clear(self) -> int:
        """Drop every group; return how many there were."""
        count = len(self._groups)
        self._groups.clear()
        self._arrived.clear()
        return count

    def oldest(self) -> int | None:
        """Return the oldest stamp with a group, or None."""
        return min(self._groups, default=None)
