"""The plant emulator: emulated drives around the true arm, advanced with time passed in.

No I/O and no clock: frames go in with :meth:`PlantEmulator.receive`, time moves with
:meth:`PlantEmulator.advance`, frames due on the bus come out of
:meth:`PlantEmulator.take_outbound`. The bus shell (``sim_bus.bus_runner``) connects it to a
python-can bus, in lockstep or in real time.

Within :meth:`advance`, each physics step of ``1 / physics_rate_hz``: frames that have arrived
are handed to their drives (replies are scheduled after the link latency), drives send their
periodic frames, each drive's torque loop follows its demand (its winding heats by the
applied torque), the person holding the arm adds their hands' torque (:mod:`sim_bus.support`),
and the true arm (RK4, true parameters, friction, disturbance) moves; then the encoders sample
it. Each drive sits on its joint as its mounting says: its torque reaches the joint as
``s·n·τ`` and its encoder reads ``s·n·(q − z)`` (drive units: what the daemon's calibration
maps back).
"""

import heapq
import itertools
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from drives.frame import CanFrame
from exohil.arm_model import gravity_vector
from exohil.errors import SimulationError
from exohil.plant import CompiledPlant, PlantState, brake_engage, is_finite, rk4_advance
from sim_bus.faults import DriveFault, FaultParams, LinkFaults
from sim_bus.hardware import DriveHardware
from sim_bus.support import DriveMounting, PassiveSupport, SupportParams


@dataclass(frozen=True, slots=True)
class ErrorFrame:
    """An error frame the emulator puts on the bus (bus-off / error-frame fault injection)."""

    reason: str


OutFrame = CanFrame | ErrorFrame


class EmulatedDrive(Protocol):
    """What the emulator needs from one protocol's emulated drive."""

    hw: DriveHardware

    def accepts(self, frame: CanFrame) -> bool:
        """True for frames this drive listens to (its own ids, broadcasts)."""
        ...

    def on_frame(self, t_s: float, frame: CanFrame) -> list[CanFrame]:
        """Handle one received frame; return the frames sent in answer."""
        ...

    def periodic(self, t_s: float) -> list[CanFrame]:
        """Unsolicited frames due at ``t_s`` (heartbeat)."""
        ...

    def torque_demand(self, t_s: float) -> float:
        """Torque asked of the current loop at ``t_s``, N·m."""
        ...

    def power_stage_on(self) -> bool:
        """True while the drive may apply torque (a holding brake is released)."""
        ...

    def on_fault(self, t_s: float, fault: DriveFault) -> list[CanFrame]:
        """Enter or clear a drive fault; return frames announcing it (EMCY)."""
        ...

    def reboot(self, t_s: float) -> list[CanFrame]:
        """Power-cycle the drive; return frames sent at once."""
        ...


@dataclass(slots=True)
class EmulatorStats:
    """Counters of the emulator."""

    rx: int = 0
    tx: int = 0
    dropped_to_drive: int = 0
    dropped_to_daemon: int = 0
    duplicated: int = 0
    corrupted: int = 0
    unaddressed: int = 0
    babble: int = 0
    error_frames: int = 0


class PlantEmulator:
    """Two emulated drives on the true arm.

    Args:
        plant: The true plant (``compile_plant`` with the plant's true parameters).
        initial: True initial state.
        drives: One emulated drive per joint (their ``hw.joint`` in joint order).
        rng: Random generator for link faults and babble; pass the one the drives' hardware
            uses, seeded, so that a run is reproducible.
        faults: Faults present from the start.
        physics_rate_hz: Rate of the physics and drive steps.
        babble_ids: Arbitration ids garbage frames are sent on.
        mounting: How each drive sits on its joint (default: reads the joint).
        support: The person holding the arm (default: nobody).
    """

    def __init__(
        self,
        plant: CompiledPlant,
        initial: PlantState,
        drives: Sequence[EmulatedDrive],
        rng: random.Random,
        faults: FaultParams | None = None,
        physics_rate_hz: float = 2000.0,
        babble_ids: Sequence[int] = (),
        mounting: Sequence[DriveMounting] = (DriveMounting(), DriveMounting()),
        support: PassiveSupport | None = None,
    ) -> None:
        self.plant = plant
        self.mounting = tuple(mounting)
        self.support = support or PassiveSupport(SupportParams(), (initial.q1_rad, initial.q2_rad))
        self.state = initial
        self.drives = list(drives)
        self.rng = rng
        self.physics_period_s = 1.0 / physics_rate_hz
        self.now_s = 0.0
        self.stats = EmulatorStats()
        self.babble_ids = tuple(babble_ids)
        faults = faults or FaultParams()
        self.link = faults.link
        self.babble_rate_hz = faults.babble_rate_hz
        self.error_frame_rate_hz = faults.error_frame_rate_hz
        self._seq = itertools.count()
        self._inbound: list[tuple[float, int, CanFrame]] = []
        self._outbound: list[tuple[float, int, OutFrame]] = []
        self._drop_next: list[tuple[int, bytes]] = []
        for drive, joint_faults in zip(self.drives, faults.joints, strict=False):
            drive.hw.silent = joint_faults.silent
            drive.hw.set_stuck(joint_faults.stuck_encoder)
            if joint_faults.drive_fault != "none":
                self._schedule_all(0.0, drive.on_fault(0.0, DriveFault(joint_faults.drive_fault)))

    # -- frames -------------------------------------------------------------------------

    def _delay(self) -> float:
        link = self.link
        jitter = self.rng.uniform(0.0, link.jitter_s) if link.jitter_s > 0.0 else 0.0
        return link.latency_s + jitter

    def receive(self, frame: CanFrame) -> None:
        """A frame from the daemon reaches the bus now (it may be lost or delayed)."""
        if self._drop_next and self._drop_targeted(frame):
            self.stats.dropped_to_drive += 1
            return
        if self.link.drop_rate_to_drive > 0.0 and self.rng.random() < self.link.drop_rate_to_drive:
            self.stats.dropped_to_drive += 1
            return
        self.stats.rx += 1
        heapq.heappush(self._inbound, (self.now_s + self._delay(), next(self._seq), frame))

    def _drop_targeted(self, frame: CanFrame) -> bool:
        """True (and the request used up) if ``frame`` is one :meth:`drop_next_frame` asked for."""
        for i, (joint, data) in enumerate(self._drop_next):
            if frame.data == data and self.drives[joint].accepts(frame):
                del self._drop_next[i]
                return True
        return False

    def _schedule(self, t_s: float, frame: OutFrame) -> None:
        if isinstance(frame, CanFrame):
            if (
                self.link.drop_rate_to_daemon > 0.0
                and self.rng.random() < self.link.drop_rate_to_daemon
            ):
                self.stats.dropped_to_daemon += 1
                return
            rate = self.link.corrupt_rate_to_daemon
            if rate > 0.0 and frame.data and self.rng.random() < rate:
                self.stats.corrupted += 1
                frame = self._flip_bit(frame)
            if self.link.duplicate_rate > 0.0 and self.rng.random() < self.link.duplicate_rate:
                self.stats.duplicated += 1
                heapq.heappush(self._outbound, (t_s + self._delay(), next(self._seq), frame))
        heapq.heappush(self._outbound, (t_s + self._delay(), next(self._seq), frame))

    def _flip_bit(self, frame: CanFrame) -> CanFrame:
        """``frame`` with one random data bit flipped."""
        bit = self.rng.randrange(8 * len(frame.data))
        data = bytearray(frame.data)
        data[bit // 8] ^= 1 << (bit % 8)
        return CanFrame(frame.arbitration_id, bytes(data), frame.is_extended_id, frame.is_fd)

    def _schedule_all(self, t_s: float, frames: Sequence[OutFrame]) -> None:
        for frame in frames:
            self._schedule(t_s, frame)

    def take_outbound(self) -> list[OutFrame]:
        """Frames due on the bus by now, in order of their due time."""
        due = []
        while self._outbound and self._outbound[0][0] <= self.now_s + 1e-12:
            due.append(heapq.heappop(self._outbound)[2])
        self.stats.tx += len(due)
        return due

    # -- time -----------------------------------------------------------------------------

    def advance(self, dt_s: float) -> None:
        """Advance the emulation by ``dt_s`` seconds.

        Raises:
            SimulationError: the true plant state became non-finite.
        """
        steps = max(1, round(dt_s / self.physics_period_s))
        h = dt_s / steps
        for _ in range(steps):
            self._physics_step(h)

    def _physics_step(self, h: float) -> None:
        t = self.now_s
        while self._inbound and self._inbound[0][0] <= t + 1e-12:
            frame = heapq.heappop(self._inbound)[2]
            handled = False
            for drive in self.drives:
                if drive.accepts(frame):
                    handled = True
                    if not drive.hw.is_silent(t):
                        self._schedule_all(t, drive.on_frame(t, frame))
            if not handled:
                self.stats.unaddressed += 1
        for drive in self.drives:
            if not drive.hw.is_silent(t):
                self._schedule_all(t, drive.periodic(t))
        self._bus_faults(t, h)
        applied = [d.hw.actuator.step(d.torque_demand(t), h) for d in self.drives]
        for drive, applied_nm in zip(self.drives, applied, strict=True):
            trip = drive.hw.winding.step(applied_nm, h)
            if trip is not None:  # the drive's own over-temperature protection
                hw = drive.hw
                if trip:
                    self._schedule_all(t, drive.on_fault(t, DriveFault.OVER_TEMPERATURE))
                elif hw.fault is DriveFault.OVER_TEMPERATURE:
                    self._schedule_all(t, drive.on_fault(t, DriveFault.NONE))
        x = self.state
        torques = [m.joint_torque_nm(a) for a, m in zip(applied, self.mounting, strict=False)]
        driven = (torques[0], torques[1] if len(torques) > 1 else 0.0)
        powered = [d.power_stage_on() for d in self.drives]
        hands = self.support.torques_nm(
            t,
            (x.q1_rad, x.q2_rad),
            (x.w1_rad_s, x.w2_rad_s),
            gravity_vector(self.plant.arm, x.q1_rad, x.q2_rad),
            (powered[0], powered[1] if len(powered) > 1 else False),
            driven,
        )
        tau = (driven[0] + hands[0], driven[1] + hands[1])
        braked = self._braked()
        if (braked[0] and x.w1_rad_s != 0.0) or (braked[1] and x.w2_rad_s != 0.0):
            # An ideal brake engaging: its joint stops at once, the other keeps its momentum.
            self.state = brake_engage(self.plant, x, braked)
        self.state = rk4_advance(self.plant, t, self.state, tau, h, 1, braked)
        if not is_finite(self.state):
            raise SimulationError(f"emulated plant state became non-finite at t = {t + h:.4f} s")
        x = self.state
        for drive, m, q, w in zip(
            self.drives, self.mounting, (x.q1_rad, x.q2_rad), (x.w1_rad_s, x.w2_rad_s), strict=False
        ):
            drive.hw.sensor.update(m.drive_position_rad(q), m.drive_velocity_rad_s(w), h)
            drive.hw.advance_creep(t + h)
        self.now_s = t + h

    def _braked(self) -> tuple[bool, bool]:
        """Per joint: held by its engaged holding brake (see ``holding_brake``)."""
        held = [d.hw.params.holding_brake and not d.power_stage_on() for d in self.drives]
        return (held[0], held[1] if len(held) > 1 else False)

    def _bus_faults(self, t: float, h: float) -> None:
        if (
            self.babble_rate_hz > 0.0
            and self.babble_ids
            and self.rng.random() < self.babble_rate_hz * h
        ):
            length = self.rng.randrange(0, 9)
            data = bytes(self.rng.randrange(256) for _ in range(length))
            self.stats.babble += 1
            self._schedule(t, CanFrame(self.rng.choice(self.babble_ids), data))
        if self.error_frame_rate_hz > 0.0 and self.rng.random() < self.error_frame_rate_hz * h:
            self.stats.error_frames += 1
            self._schedule(t, ErrorFrame("injected error frame"))

    # -- fault injection (the API tests and the bench control path use) ------------------

    def set_link_faults(self, link: LinkFaults) -> None:
        """Replace the link faults (drops, latency, jitter, duplicates)."""
        self.link = link

    def set_stuck_encoder(
        self, joint: int, stuck: bool = True, velocity_live: bool = False
    ) -> None:
        """Freeze (or release) joint ``joint``'s reported position (``velocity_live``: its
        velocity goes on being reported; else it reads 0 too)."""
        self.drives[joint].hw.set_stuck(stuck, velocity_live)

    def encoder_jump(self, joint: int, delta_rad: float) -> None:
        """Make joint ``joint``'s encoder jump by ``delta_rad``."""
        self.drives[joint].hw.sensor.jump(delta_rad)

    def encoder_creep(self, joint: int, step_rad: float, interval_s: float, steps: int) -> None:
        """Make joint ``joint``'s encoder creep: ``steps`` shifts of ``step_rad``, one every
        ``interval_s`` (each can be kept under the daemon's jump threshold; the velocity
        estimate sees none of them). ``steps`` = 0 stops a creep (the offset built stays)."""
        self.drives[joint].hw.set_creep(self.now_s, step_rad, interval_s, steps)

    def drop_next_frame(self, joint: int, data: bytes) -> None:
        """Lose the next frame from the daemon to joint ``joint``'s drive whose data is
        ``data`` (e.g. one MIT "enter motor mode"); other frames pass."""
        self._drop_next.append((joint, bytes(data)))

    def clear_frame_drops(self) -> None:
        """Forget the :meth:`drop_next_frame` requests not used up yet."""
        self._drop_next.clear()

    def set_drive_fault(self, joint: int, fault: DriveFault) -> None:
        """Raise (or clear, with ``DriveFault.NONE``) a drive fault on joint ``joint``."""
        self._schedule_all(self.now_s, self.drives[joint].on_fault(self.now_s, fault))

    def set_silent(self, joint: int, silent: bool = True) -> None:
        """Make joint ``joint``'s drive stop (or resume) receiving and sending."""
        self.drives[joint].hw.silent = silent

    def reboot(self, joint: int) -> None:
        """Power-cycle joint ``joint``'s drive."""
        self._schedule_all(self.now_s, self.drives[joint].reboot(self.now_s))

    def set_babble(self, rate_hz: float) -> None:
        """Send garbage frames on the drives' ids at ``rate_hz`` (0 stops)."""
        self.babble_rate_hz = rate_hz

    def set_error_frames(self, rate_hz: float) -> None:
        """Send error frames at ``rate_hz`` (0 stops)."""
        self.error_frame_rate_hz = rate_hz

    def move_by_hand(self, joint: int, delta_rad: float, duration_s: float) -> None:
        """The person moves joint ``joint`` by ``delta_rad`` (joint angle) over ``duration_s``
        (minimum jerk, from where it is; needs ``emulator.support.enabled``)."""
        q = (self.state.q1_rad, self.state.q2_rad)[joint]
        self.support.move(joint, delta_rad, duration_s, self.now_s, q)

    def applied_torques_nm(self) -> tuple[float, ...]:
        """Torque each drive applies right now (after its current loop), N·m."""
        return tuple(d.hw.actuator.applied_nm for d in self.drives)
