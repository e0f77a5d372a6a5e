"""The emulator's imperative shell: connects a :class:`PlantEmulator` to a python-can bus.

The composition root opens the bus and hands it in; this module is the emulator's python-can
edge (messages in and out, error frames), as ``exohil.transport`` is the daemon's.

* **In step with a caller's clock** (:meth:`BusRunner.service`): the caller advances the
  emulation by the time that passed on its clock — the daemon's loop with the in-process
  emulator advances it to the end of each tick's period, and through the time a stalled loop
  did not run (``exohil.daemon.loop``); deterministic on python-can's ``virtual`` bus with a
  simulated clock (lockstep tests, faster than real time).
* **Real time** (:meth:`BusRunner.run_realtime`): its own loop on the monotonic clock with
  absolute deadlines at the physics rate, until a stop event is set (``exohil emulate``
  runs this in its own process; tests run it in a thread).
"""

import logging
import threading
import time
from collections.abc import Callable

import can

from drives.errors import FrameError
from drives.frame import CanFrame
from sim_bus.control import ControlError, apply_command
from sim_bus.emulator import ErrorFrame, OutFrame, PlantEmulator

log = logging.getLogger(__name__)

#: Most physics periods a real-time step catches up at once (see ``run_realtime``).
MAX_CATCH_UP_PERIODS = 20


def _frame(msg: can.Message) -> CanFrame:
    """A received python-can data frame as the emulator's frame.

    Raises:
        FrameError: the message is a remote frame or not a valid data frame.
    """
    if msg.is_remote_frame:
        raise FrameError("is_remote_frame", True, "remote frames carry no data")
    return CanFrame(msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.is_fd)


def _message(frame: OutFrame) -> can.Message:
    """The python-can message for a frame the emulator sends (an error frame included)."""
    if isinstance(frame, ErrorFrame):
        return can.Message(is_error_frame=True, arbitration_id=0x004, data=b"\x00" * 8)
    return can.Message(
        arbitration_id=frame.arbitration_id,
        data=frame.data,
        is_extended_id=frame.is_extended_id,
        is_fd=frame.is_fd,
    )


class BusRunner:
    """Moves frames between a python-can bus and the emulator.

    Args:
        emulator: The emulator (owned by the caller).
        bus: An open bus (owned by the caller; not shut down here).
        lock: Held while the emulator is touched, so fault injection from another thread
            (the bench control path) is safe during a real-time run.
    """

    def __init__(
        self, emulator: PlantEmulator, bus: can.BusABC, lock: "threading.Lock | None" = None
    ) -> None:
        self.emulator = emulator
        self.bus = bus
        self.lock = lock or threading.Lock()
        self.malformed_rx = 0
        self.send_errors = 0
        self.lost_s = 0.0

    def poll(self) -> int:
        """Hand every frame waiting on the bus to the emulator; return how many."""
        count = 0
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return count
            if msg.is_error_frame:
                continue
            try:
                frame = _frame(msg)
            except FrameError:
                self.malformed_rx += 1
                continue
            self.emulator.receive(frame)
            count += 1

    def flush(self) -> int:
        """Send every frame the emulator has due; return how many were sent."""
        sent = 0
        for frame in self.emulator.take_outbound():
            try:
                self.bus.send(_message(frame), timeout=0.0)
            except (can.CanError, OSError) as exc:
                self.send_errors += 1
                log.warning("emulator: send failed: %s", exc)
            else:
                sent += 1
        return sent

    def inject_fault(self, command: object) -> dict[str, object]:
        """Apply one fault-injection command (:mod:`sim_bus.control`) under the lock.

        Returns:
            The command's reply; a malformed command changes nothing and is answered
            ``{"ok": False, "error": ...}`` naming the offending key.
        """
        try:
            with self.lock:
                return apply_command(self.emulator, command)
        except ControlError as exc:
            return {"ok": False, "error": str(exc)}

    def service(self, dt_s: float) -> None:
        """Take the daemon's frames, advance ``dt_s`` (sub-stepped at the physics rate, the
        drives' watchdogs included), send what is due."""
        with self.lock:
            self.poll()
            self.emulator.advance(dt_s)
            self.flush()

    def run_realtime(
        self,
        stop: threading.Event,
        period_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> int:
        """Run on the wall clock until ``stop`` is set; return the number of late periods.

        Each period: sleep to the next absolute deadline, take frames, advance, send due
        frames. The plant keeps physical time: after a late wake-up it is advanced by every
        period that elapsed (in physics steps), and the lateness is counted — up to
        ``MAX_CATCH_UP_PERIODS`` at once: a machine too slow to emulate in real time would
        otherwise spiral (each catch-up taking longer than the time it covers); beyond that the
        emulation falls behind the wall clock and the lost time is counted in ``lost_s``.
        """
        period = period_s if period_s is not None else self.emulator.physics_period_s
        late = 0
        due = clock() + period
        while not stop.is_set():
            remaining = due - clock()
            if remaining > 0.0:
                stop.wait(remaining)
            elapsed_periods = 1 + max(0, int((clock() - due) / period))
            late += elapsed_periods - 1
            advance = min(elapsed_periods, MAX_CATCH_UP_PERIODS)
            self.lost_s += (elapsed_periods - advance) * period
            self.service(advance * period)
            due += elapsed_periods * period
        return late
