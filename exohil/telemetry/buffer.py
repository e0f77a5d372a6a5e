"""A bounded hand-off from the control loop to a telemetry worker that never blocks."""

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class DropBuffer(Generic[T]):
    """Bounded FIFO between one producer (the loop) and one consumer (a worker).

    :meth:`offer` never blocks: when the buffer is full the *oldest* queued item is dropped
    and counted, so after a stall the consumer resumes with the newest data (and the samples
    it then sends carry the drop count). ``collections.deque`` appends and pops are atomic in
    CPython, so producer and consumer need no lock.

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
        """Queue ``item``; False if the oldest queued item had to be dropped for it.

        Real-time: O(1), no lock, no allocation beyond one deque slot.
        """
        self.offered += 1
        items = self._items
        kept = True
        if len(items) >= self.capacity:
            try:
                items.popleft()
            except IndexError:  # the consumer emptied it meanwhile
                pass
            else:
                self.dropped += 1
                kept = False
        items.append(item)
        return kept

    def take(self, limit: int | None = None) -> list[T]:
        """Remove and return up to ``limit`` items (all queued ones by default), oldest first."""
        items = self._items
        count = len(items) if limit is None else min(limit, len(items))
        taken: list[T] = []
        try:
            for _ in range(count):
                taken.append(items.popleft())
        except IndexError:  # the producer dropped the oldest meanwhile
            pass
        return taken

    def __len__(self) -> int:
        return len(self._items)
