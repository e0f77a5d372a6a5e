"""A bounded hand-off from the control loop to the telemetry worker that never blocks."""

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class DropBuffer(Generic[T]):
    """Bounded FIFO between one producer (the loop) and one consumer (the worker).

    :meth:`offer` never blocks and never allocates beyond the deque's own nodes: when the
    buffer is full the offered item is dropped and counted. ``collections.deque`` appends and
    pops are atomic in CPython, so producer and consumer need no lock.

    Args:
        capacity: Items held at most.

    Attributes:
        offered: Items offered so far.
        dropped: Items dropped because the buffer was full.
    """

    __slots__ = ("_items", "capacity", "dropped", "offered")

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._items: deque[T] = deque()
        self.capacity = capacity
        self.offered = 0
        self.dropped = 0

    def offer(self, item: T) -> bool:
        """Queue ``item``; False (and counted) if the buffer is full.

        Real-time: O(1), no lock, no allocation beyond one deque slot.
        """
        self.offered += 1
        if len(self._items) >= self.capacity:
            self.dropped += 1
            return False
        self._items.append(item)
        return True

    def take(self, limit: int | None = None) -> list[T]:
        """Remove and return up to ``limit`` items (all queued ones by default), oldest first."""
        items = self._items
        count = len(items) if limit is None else min(limit, len(items))
        return [items.popleft() for _ in range(count)]

    def __len__(self) -> int:
        return len(self._items)
