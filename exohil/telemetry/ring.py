"""A single-producer ring of fixed-size records in shared memory that never blocks its producer.

The control loop's process writes; the telemetry process reads. One
:class:`multiprocessing.shared_memory.SharedMemory` block holds a header and ``capacity``
record slots of one numpy structured dtype (:func:`record_dtype`); record ``seq`` (0, 1, 2, …)
goes into slot ``seq % capacity``, and its first field is ``seq`` itself.

Header (int64 words in the machine's byte order, each stored whole):

=====  =====================================================================================
word   what
=====  =====================================================================================
0      ``written``: records published so far (the producer's sequence number)
1      ``read``: records the consumer has taken so far (the consumer's position)
2      ``lost``: records the consumer found overwritten before it could read them
3      ``capacity``, 4 ``itemsize``: what the block was created with (checked on attach)
=====  =====================================================================================

The protocol is a seqlock whose sequence is ``written``, made safe on any memory model:

* The producer (:class:`RingWriter`) packs each record into its slot with one
  :meth:`struct.Struct.pack_into`, then publishes: a memory fence, then
  the new ``written`` in one aligned 8-byte store. A reader that sees that ``written`` sees
  every record below it complete, whatever order the processor makes stores visible in
  (x86-64 keeps program order; ARM and POWER do not). No lock is shared with the reader, no
  system call, no allocation; it never waits: when the consumer is ``capacity`` records
  behind, the oldest unread slots are overwritten.
* The consumer (:class:`RingReader`) reads ``written``, fences, copies the slots from its
  position up to it, fences, and reads ``written`` again. A record the producer may have
  started to overwrite during the copy (sequence at or below the second ``written −
  capacity``) or whose ``seq`` field is not the one expected is discarded and counted as
  lost: a reader never returns a torn or an unpublished record.

Python has no memory-barrier primitive; the fence is a lock's release followed by its acquire
(:func:`held_lock`). CPython's locks are POSIX semaphores or mutexes (3.13 on: atomic
operations), so that pair is a release then an acquire operation, which every processor
orders: accesses before the release become visible before accesses after the acquire (ARMv8's
release-acquire is sequentially consistent; POWER's lwsync/isync; x86-64's locked
instructions are full barriers).
"""

import struct
import threading
from collections.abc import Sequence
from multiprocessing import resource_tracker
from multiprocessing.shared_memory import SharedMemory
from typing import cast

import numpy as np
import numpy.typing as npt

HEADER_BYTES = 64
_WRITTEN, _READ, _LOST, _CAPACITY, _ITEMSIZE = range(5)
#: A header word: int64 in the machine's byte order (``struct``'s native ``q`` stores it with
#: one 8-byte copy, which an aligned word is read and written whole by).
_WORD = "=i8"

#: numpy type codes a ring field may have, and their :mod:`struct` codes.
_STRUCT_CODES = {"<i8": "q", "<f8": "d", "|u1": "B", "|b1": "?", "<u4": "I", "<i4": "i"}


def record_dtype(fields: Sequence[tuple[str, str]]) -> np.dtype[np.void]:
    """The packed structured dtype of a ring record: ``seq`` (int64) first, then ``fields``
    (name, numpy type: ``<i8``, ``<f8``, ``<i4``, ``<u4``, ``|u1``, ``|b1`` or ``|S<n>``)."""
    return np.dtype([("seq", "<i8"), *fields])


def struct_format(dtype: np.dtype[np.void]) -> str:
    """The :mod:`struct` format that packs one record of ``dtype`` byte for byte.

    Raises:
        ValueError: a field type with no struct equivalent.
    """
    codes = []
    assert dtype.names is not None
    for name in dtype.names:
        field = dtype.fields[name][0] if dtype.fields is not None else None
        if field is None:
            raise ValueError(f"{name}: not a field")
        if field.kind == "S":
            codes.append(f"{field.itemsize}s")
            continue
        code = _STRUCT_CODES.get(field.str)
        if code is None:
            raise ValueError(f"{name}: type {field.str} cannot go in a ring record")
        codes.append(code)
    fmt = "<" + "".join(codes)
    if struct.calcsize(fmt) != dtype.itemsize:
        raise ValueError(f"struct {fmt} is not {dtype.itemsize} bytes")
    return fmt


def held_lock() -> threading.Lock:
    """A lock, acquired: ``release()`` then ``acquire()`` on it is this thread's memory fence
    (every load and store before it is visible to other processors before any after it).

    Uncontended (only its holder uses it), the pair makes no system call: a release operation
    followed by an acquire operation (module docstring).
    """
    lock = threading.Lock()
    lock.acquire()
    return lock


class _Ring:
    """The shared block and numpy views of its header and slots."""

    def __init__(self, shm: SharedMemory, dtype: np.dtype[np.void], capacity: int) -> None:
        self.shm = shm
        self.dtype = dtype
        self.capacity = capacity
        self.itemsize = dtype.itemsize
        self.header: npt.NDArray[np.int64] = np.ndarray(
            (HEADER_BYTES // 8,), dtype=_WORD, buffer=shm.buf
        )
        self.slots: npt.NDArray[np.void] = np.ndarray(
            (capacity,), dtype=dtype, buffer=shm.buf, offset=HEADER_BYTES
        )

    @property
    def name(self) -> str:
        """The shared-memory block's name (what the other process attaches to)."""
        return self.shm.name

    @property
    def written(self) -> int:
        """Records the producer published so far."""
        return int(self.header[_WRITTEN])

    @property
    def read(self) -> int:
        """Records the consumer took so far."""
        return int(self.header[_READ])

    @property
    def lost(self) -> int:
        """Records the consumer found overwritten before it read them."""
        return int(self.header[_LOST])

    def _release(self) -> None:
        # the views hold exported pointers into the buffer: drop them before closing it
        del self.header, self.slots
        self.shm.close()


class RingWriter(_Ring):
    """The producer's end: creates the block (and unlinks it on :meth:`close`).

    A record is written with :meth:`write` (published at once) or :meth:`stage` (published
    by the next :meth:`publish`). A packer that passes a record's fields straight from its
    objects (:mod:`exohil.telemetry.layout`, real-time) does what :meth:`stage` does itself:
    ``pack_into(buf, slot(next_seq), next_seq, *fields)``, then ``next_seq += 1``.

    Args:
        dtype: The record dtype (:func:`record_dtype`).
        capacity: Record slots.

    Attributes:
        buf: The shared block.
        pack_into: Packs one record (``seq`` first) at a byte offset of ``buf``
            (:meth:`struct.Struct.pack_into`).
        next_seq: The next record's ``seq`` (records written so far, published or staged).
    """

    def __init__(self, dtype: np.dtype[np.void], capacity: int) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        shm = SharedMemory(create=True, size=HEADER_BYTES + capacity * dtype.itemsize)
        super().__init__(shm, dtype, capacity)
        self.header[:] = 0
        self.header[_CAPACITY] = capacity
        self.header[_ITEMSIZE] = dtype.itemsize
        self.pack_into = struct.Struct(struct_format(dtype)).pack_into
        self.buf = cast(memoryview, shm.buf)
        self._store = struct.Struct("q").pack_into  # native: one 8-byte copy
        self._fence = held_lock()
        self.next_seq = 0
        self._closed = False

    def slot(self, seq: int) -> int:
        """The byte offset in :attr:`buf` of record ``seq``'s slot."""
        return HEADER_BYTES + seq % self.capacity * self.itemsize

    def write(self, *values: object) -> None:
        """Publish one record (``values``: the fields after ``seq``, in dtype order).

        Real-time: one ``pack_into`` of the record, a fence, one store of the header word;
        never blocks.
        """
        self.stage(*values)
        self.publish()

    def stage(self, *values: object) -> None:
        """Write one record without publishing it yet (:meth:`publish` makes every staged
        record visible at once).

        Real-time: one ``pack_into``; never blocks.
        """
        seq = self.next_seq
        self.pack_into(self.buf, HEADER_BYTES + seq % self.capacity * self.itemsize, seq, *values)
        self.next_seq = seq + 1

    def publish(self) -> None:
        """Make the records written so far visible to the reader: a fence, then ``written``.

        Real-time: a lock released and acquired (uncontended) and one 8-byte store.
        """
        self._fence.release()
        self._fence.acquire()
        self._store(self.buf, 0, self.next_seq)

    @property
    def unread(self) -> int:
        """Records published but not yet taken by the consumer (its lag)."""
        return self.next_seq - int(self.header[_READ])

    def close(self) -> None:
        """Unmap and unlink the block; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        del self.buf
        self._release()
        self.shm.unlink()


class RingReader(_Ring):
    """The consumer's end, attached by name in another process.

    Args:
        name: The block's name (:attr:`RingWriter.name`).
        dtype: The record dtype it was created with.
        other_process: The writer is in another process (False: in this one, as in tests).
        publish: Write this reader's position and losses into the header (the ring's one
            consumer does; a second reader of the same ring keeps them to itself,
            :attr:`missed` counts its losses).

    Raises:
        ValueError: the block's header does not match ``dtype``.
    """

    def __init__(
        self,
        name: str,
        dtype: np.dtype[np.void],
        other_process: bool = True,
        publish: bool = True,
    ) -> None:
        shm = SharedMemory(name=name)
        if other_process:
            # Python < 3.13 registers every attached block with this process's resource
            # tracker, which would unlink it when this process exits: the producer owns it.
            resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
        head = np.ndarray((HEADER_BYTES // 8,), dtype=_WORD, buffer=shm.buf)
        capacity, itemsize = int(head[_CAPACITY]), int(head[_ITEMSIZE])
        del head
        if itemsize != dtype.itemsize:
            shm.close()
            raise ValueError(f"ring {name}: records of {itemsize} B, expected {dtype.itemsize} B")
        super().__init__(shm, dtype, capacity)
        self._next = 0
        self._publish = publish
        self._fence = held_lock()
        self.missed = 0
        self._closed = False

    def take(self, limit: int) -> tuple[npt.NDArray[np.void], int]:
        """Copy up to ``limit`` records from this reader's position, oldest first.

        Returns:
            The records (a copy, in sequence order) and how many records before or among them
            were lost (overwritten before or while they were copied).
        """
        written = self.written
        self._fence.release()  # the slots below ``written`` are read after it
        self._fence.acquire()
        start = self._next
        lost = 0
        if written - start > self.capacity:
            lost = written - self.capacity - start
            start = written - self.capacity
        end = min(written, start + limit)
        records = self.slots[np.arange(start, end) % self.capacity]
        self._fence.release()  # the copy is complete before ``written`` is read again
        self._fence.acquire()
        # the producer may have overwritten slots while they were copied: keep what is safe
        safe_from = self.written - self.capacity + 1
        expected = np.arange(start, end)
        good = (expected >= safe_from) & (records["seq"] == expected)
        if not good.all():
            lost += int(np.count_nonzero(~good))
            records = records[good]
        self._next = end
        self.missed += lost
        if self._publish:
            self.header[_READ] = end
            if lost:
                self.header[_LOST] += lost
        return records, lost

    def close(self) -> None:
        """Unmap the block (the producer unlinks it); safe to call twice."""
        if not self._closed:
            self._closed = True
            self._release()
