"""An emulated CiA 402 drive in cyclic synchronous torque (mode 10) for one joint.

As a real CANopen drive behaves:

* **NMT**: sends a boot-up message, starts PRE-OPERATIONAL; START → OPERATIONAL, STOP,
  ENTER PRE-OPERATIONAL, RESET NODE / COMMUNICATION (reboot); PDOs only in OPERATIONAL.
* **Heartbeat producer** every 0x1017 ms (SDO-writable).
* **Heartbeat consumer** (0x1016:01: node id in bits 23-16, time in ms in bits 15-0, CiA 301):
  monitoring starts with the first heartbeat of that node; none for longer than the consumer
  time → EMCY 0x8130 (heartbeat error, error register: generic + communication) and, while
  the power stage is on, the reaction 0x6007 asks for (1 FAULT, 2 disable voltage, 3 quick
  stop: torque off at once in each; 0 nothing). A drive that is not enabled only reports it.
  A later heartbeat resumes monitoring; NMT reset clears it.
* **SDO server** (expedited upload/download) over the object dictionary that python-canopen
  parses from ``drives/data/cia402_cst.eds`` (canopen's own LocalNode runs its own threads and
  network, which a lockstep emulation cannot drive; the per-frame protocol is small).
* **PDOs on SYNC**: RPDO1 (controlword + target torque) is latched when received and takes
  effect at the next SYNC; every SYNC the drive answers with TPDO1 (statusword + torque actual)
  and TPDO2 (position + velocity actual), and, once mapped, TPDO3 (the winding temperature,
  manufacturer object 0x2100 in 0.1 °C) on every n-th SYNC (0x1802:02 = n).
* **Power state machine** from :mod:`drives.cia402_state` (controlword table, automatic
  transitions); torque only in OPERATION_ENABLED.
* **Homing** (mode 6, methods 37 and 35: the current position is the home position): in
  OPERATION ENABLED, a rising edge of controlword bit 4 (written over SDO) makes the drive
  report the home offset 0x607C (counts) here from then on, and sets statusword bits 12
  (homing attained) and 10 (target reached); any other method reports homing error (bit 13).
  The statusword 0x6041 and the actual values 0x6064 / 0x606C are served over SDO as the
  TPDOs report them; the identity object 0x1018 carries a serial number made of the node id.
* **Faults**: a drive fault (over-current 0x2310, under-voltage 0x3220, over-temperature
  0x4210), or no RPDO for the command timeout while enabled (RPDO timeout, EMCY 0x8250), drops
  the drive to FAULT with an EMCY; fault reset (controlword bit 7 edge) once the condition has
  cleared returns it to SWITCH ON DISABLED and sends the EMCY error reset (0x0000).
"""

import struct
from typing import Final

from drives.canopen_ids import CobFunction, cob_id
from drives.cia301 import (
    Emcy,
    NmtCommand,
    NmtState,
    decode_heartbeat,
    decode_nmt,
    encode_emcy,
    encode_heartbeat,
)
from drives.cia402 import AbortConnectionOption, Cia402Codec, ObjectIndex, OperationMode
from drives.cia402_homing import HOMING_START_BIT, HomingMethod, HomingStatus
from drives.cia402_state import (
    AUTOMATIC_TRANSITIONS,
    Cia402State,
    StatusBits,
    apply_controlword,
    on_internal_fault,
    statusword_for,
)
from drives.errors import DecodeError, DriveError
from drives.frame import CanFrame
from sim_bus.config import EmulatorParams
from sim_bus.faults import DriveFault
from sim_bus.hardware import DriveHardware

_EMCY_CODES: Final = {
    DriveFault.OVER_CURRENT: 0x2310,
    DriveFault.UNDER_VOLTAGE: 0x3220,
    DriveFault.OVER_TEMPERATURE: 0x4210,
}
_RPDO_TIMEOUT_EMCY: Final = 0x8250
_HEARTBEAT_EMCY: Final = 0x8130
_ERROR_REGISTER_GENERIC: Final = 0x01
_ERROR_REGISTER_COMMUNICATION: Final = 0x10
_HEARTBEAT_FIRST: Final = 0x701
_HEARTBEAT_LAST: Final = 0x77F
_SDO_ABORT_NO_OBJECT: Final = 0x06020000
_SDO_ABORT_READ_ONLY: Final = 0x06010002
_SDO_ABORT_WRITE_ONLY: Final = 0x06010001
_SDO_ABORT_BAD_COMMAND: Final = 0x05040001
_SDO_ABORT_LENGTH: Final = 0x06070010
_SDO_HEAD: Final = struct.Struct("<BHB")
_SERIAL_BASE: Final = 0xE0000000
"""The emulated drives' serial numbers (0x1018:04): this plus the node id."""


class ObjectStore:
    """Object values of one drive, validated against python-canopen's object dictionary."""

    def __init__(self, node_id: int) -> None:
        from drives.cia402_od import load_object_dictionary  # noqa: PLC0415 - needs canopen

        self.od = load_object_dictionary(node_id)
        self.values: dict[tuple[int, int], int] = {}
        self.reset()

    def reset(self) -> None:
        """Back to the EDS defaults (power-on), with the drive's own rated torque."""
        self.values.clear()
        for obj in self.od.values():
            members = obj.values() if hasattr(obj, "values") else [obj]
            for var in members:
                default = getattr(var, "default", None)
                if isinstance(default, int):
                    self.values[(var.index, var.subindex)] = default

    def variable(self, index: int, subindex: int) -> object | None:
        """The canopen variable at (index, subindex), or None."""
        try:
            return self.od.get_variable(index, subindex)
        except (KeyError, TypeError):
            return None

    def get(self, index: int, subindex: int = 0, default: int = 0) -> int:
        """Current value of an object (0 when it has no value)."""
        return self.values.get((index, subindex), default)


class Cia402EmulatedDrive:
    """One joint's CiA 402 CST drive (mutable state, no I/O; time is an argument)."""

    def __init__(
        self,
        hw: DriveHardware,
        codec: Cia402Codec,
        boot_time_s: float = 0.05,
    ) -> None:
        self.hw = hw
        self.codec = codec
        self.node_id = codec.drive_ids[hw.joint]
        self.boot_time_s = boot_time_s
        self.store = ObjectStore(self.node_id)
        self._rated_mnm = round(codec.drives[hw.joint].scaling.rated_torque_nm * 1000)
        self._ids = {
            cob_id(CobFunction.RPDO1, self.node_id): CobFunction.RPDO1,
            cob_id(CobFunction.SDO_RX, self.node_id): CobFunction.SDO_RX,
            0x000: CobFunction.NMT,
            0x080: CobFunction.SYNC,
        }
        self._emcy_queue: list[Emcy] = []
        self._resolution_rad = codec.drives[hw.joint].scaling.position_resolution_rad
        self._velocity_resolution = codec.drives[hw.joint].scaling.velocity_resolution_rad_s
        self._power_on(0.0)

    @classmethod
    def from_params(
        cls, hw: DriveHardware, codec: Cia402Codec, params: EmulatorParams
    ) -> "Cia402EmulatedDrive":
        """The drive as the ``emulator:`` section describes it (boot time)."""
        return cls(hw, codec, params.boot_time_s)

    def _power_on(self, t_s: float) -> None:
        self.nmt = NmtState.PRE_OPERATIONAL
        self.state = AUTOMATIC_TRANSITIONS[Cia402State.NOT_READY_TO_SWITCH_ON]
        self.previous_controlword = 0
        self.pending: tuple[int, float] | None = None
        self.target_torque_nm = 0.0
        self.next_heartbeat_s = t_s
        self.boot_pending = True
        self.syncs = 0
        self.master_heard_s: float | None = None
        self.master_lost = False
        self.heartbeat_losses = 0
        self.store.reset()
        self.store.values[(ObjectIndex.MOTOR_RATED_TORQUE, 0)] = self._rated_mnm
        self.store.values[(ObjectIndex.IDENTITY, 4)] = _SERIAL_BASE + self.node_id
        self.home_rad = 0.0
        """Encoder reading (rad) that reports as 0 (shifted by homing)."""
        self.homing = HomingStatus(0)

    # -- the emulator's drive interface ---------------------------------------------------

    def accepts(self, frame: CanFrame) -> bool:
        """RPDO1 and SDO requests to this node, the NMT and SYNC broadcasts, and other nodes'
        heartbeats (the one 0x1016:01 names is consumed)."""
        if frame.is_extended_id:
            return False
        cob = frame.arbitration_id
        return cob in self._ids or (
            _HEARTBEAT_FIRST <= cob <= _HEARTBEAT_LAST
            and cob != cob_id(CobFunction.HEARTBEAT, self.node_id)
        )

    def on_frame(self, t_s: float, frame: CanFrame) -> list[CanFrame]:
        """Handle one received frame; return the frames sent in answer."""
        function = self._ids.get(frame.arbitration_id, CobFunction.HEARTBEAT)
        try:
            if function is CobFunction.HEARTBEAT:
                self._on_heartbeat(t_s, frame)
                return []
            if function is CobFunction.NMT:
                return self._on_nmt(t_s, frame)
            if function is CobFunction.SDO_RX:
                return self._on_sdo(frame)
            if self.nmt is not NmtState.OPERATIONAL:
                return []
            if function is CobFunction.RPDO1:
                setpoint = self.codec.decode_rpdo1(frame)
                self.pending = (setpoint.controlword, setpoint.torque_nm)
                self.hw.command_received(t_s)
                return []
            return self._on_sync(t_s)
        except DriveError:
            self.hw.malformed_rx += 1
            return []

    def _on_nmt(self, t_s: float, frame: CanFrame) -> list[CanFrame]:
        nmt = decode_nmt(frame)
        if nmt.node_id not in (0, self.node_id):
            return []
        if nmt.command is NmtCommand.START_REMOTE_NODE:
            self.nmt = NmtState.OPERATIONAL
        elif nmt.command is NmtCommand.STOP_REMOTE_NODE:
            self.nmt = NmtState.STOPPED
        elif nmt.command is NmtCommand.ENTER_PRE_OPERATIONAL:
            self.nmt = NmtState.PRE_OPERATIONAL
        else:
            self.reboot(t_s)
        if self.nmt is not NmtState.OPERATIONAL and self.state.applies_torque:
            self.state = Cia402State.SWITCH_ON_DISABLED
        return []

    def _consumer(self) -> tuple[int, float] | None:
        """(node id, consumer time s) from 0x1016:01, or None when not consuming."""
        entry = self.store.get(ObjectIndex.CONSUMER_HEARTBEAT_TIME, 1)
        node, time_ms = (entry >> 16) & 0x7F, entry & 0xFFFF
        return (node, time_ms / 1000.0) if node and time_ms else None

    def _on_heartbeat(self, t_s: float, frame: CanFrame) -> None:
        consumer = self._consumer()
        if consumer is not None and decode_heartbeat(frame).node_id == consumer[0]:
            self.master_heard_s = t_s
            self.master_lost = False

    def _heartbeat_lost(self, t_s: float) -> list[CanFrame]:
        """EMCY 0x8130 and the 0x6007 reaction once the consumed heartbeat is overdue."""
        consumer, heard = self._consumer(), self.master_heard_s
        if consumer is None or heard is None or self.master_lost:
            return []
        if t_s - heard <= consumer[1] + 1e-9:
            return []
        self.master_lost = True
        self.heartbeat_losses += 1
        register = _ERROR_REGISTER_GENERIC | _ERROR_REGISTER_COMMUNICATION
        emcy = encode_emcy(Emcy(self.node_id, _HEARTBEAT_EMCY, register))
        option = self.store.get(ObjectIndex.ABORT_CONNECTION_OPTION_CODE)
        if not self.power_stage_on() or option == AbortConnectionOption.NO_ACTION:
            return [emcy]
        self.target_torque_nm = 0.0
        self.hw.actuator.reset()
        if option == AbortConnectionOption.FAULT:
            self.state = on_internal_fault(self.state)
        elif option == AbortConnectionOption.QUICK_STOP:
            self.state = Cia402State.QUICK_STOP_ACTIVE
        else:
            self.state = Cia402State.SWITCH_ON_DISABLED
        return [emcy]

    def _on_sync(self, t_s: float) -> list[CanFrame]:
        if self.pending is not None:
            controlword, torque = self.pending
            self.pending = None
            new = apply_controlword(self.state, controlword, self.previous_controlword)
            if self.state is Cia402State.FAULT and new is not Cia402State.FAULT:
                if self.hw.fault is not DriveFault.NONE:
                    new = Cia402State.FAULT  # the condition is still there: reset refused
                else:
                    self._emcy_queue.append(Emcy(self.node_id, 0))
            self.state = new
            self.previous_controlword = controlword
            self.target_torque_nm = torque if new.applies_torque else 0.0
        position, velocity = self.hw.measured()
        frames = [
            self.codec.encode_tpdo1(
                self.hw.joint, self._statusword(), self.hw.actuator.applied_nm
            ).frame,
            self.codec.encode_tpdo2(self.hw.joint, position - self.home_rad, velocity).frame,
        ]
        self.syncs += 1
        if self._temperature_due():
            frames.append(self.codec.encode_tpdo3(self.hw.joint, self.hw.temperature_c()).frame)
        return frames

    def _statusword(self) -> int:
        bits = StatusBits.REMOTE
        if self.state.applies_torque:
            bits |= StatusBits.VOLTAGE_ENABLED
        return statusword_for(self.state, bits) | int(self.homing)

    def _read_object(self, index: int, subindex: int) -> int:
        """An object's value as an SDO upload reads it (the live ones from the drive)."""
        if index == ObjectIndex.MODES_OF_OPERATION_DISPLAY:
            return self.store.get(ObjectIndex.MODES_OF_OPERATION)
        if index == ObjectIndex.STATUSWORD:
            return self._statusword()
        position, velocity = self.hw.measured()
        if index == ObjectIndex.POSITION_ACTUAL_VALUE:
            return round((position - self.home_rad) / self._resolution_rad)
        if index == ObjectIndex.VELOCITY_ACTUAL_VALUE:
            return round(velocity / self._velocity_resolution)
        return self.store.get(index, subindex)

    def _write_controlword(self, word: int) -> None:
        """A controlword over SDO: the state machine, and in homing mode the start edge."""
        started = bool(word & HOMING_START_BIT) and not self.previous_controlword & HOMING_START_BIT
        new = apply_controlword(self.state, word, self.previous_controlword)
        if self.state is Cia402State.FAULT and self.hw.fault is not DriveFault.NONE:
            new = Cia402State.FAULT  # the condition is still there: reset refused
        self.state = new
        self.previous_controlword = word
        mode = self.store.get(ObjectIndex.MODES_OF_OPERATION)
        if mode != OperationMode.HOMING:
            self.homing = HomingStatus(0)
            return
        if started and self.state is Cia402State.OPERATION_ENABLED:
            method = self.store.get(ObjectIndex.HOMING_METHOD)
            if method in (HomingMethod.CURRENT_POSITION, HomingMethod.CURRENT_POSITION_LEGACY):
                offset_rad = self.store.get(ObjectIndex.HOME_OFFSET) * self._resolution_rad
                self.home_rad = self.hw.measured()[0] - offset_rad
                self.homing = HomingStatus.HOMING_ATTAINED | HomingStatus.TARGET_REACHED
            else:
                self.homing = HomingStatus.HOMING_ERROR

    def _temperature_due(self) -> bool:
        """TPDO3 is valid, maps 0x2100, and this is its n-th SYNC (type n in 1-240)."""
        store = self.store
        if store.get(ObjectIndex.TPDO3_COMMUNICATION, 1) & 0x8000_0000:
            return False
        if store.get(ObjectIndex.TPDO3_MAPPING, 0) != 1:
            return False
        every = store.get(ObjectIndex.TPDO3_COMMUNICATION, 2)
        return 1 <= every <= 240 and self.syncs % every == 0

    def _on_sdo(self, frame: CanFrame) -> list[CanFrame]:
        data = frame.data
        if len(data) != 8:
            raise DecodeError("length", len(data), "SDO requests are 8 bytes")
        command, index, subindex = _SDO_HEAD.unpack_from(data)
        reply_id = cob_id(CobFunction.SDO_TX, self.node_id)
        var = self.store.variable(index, subindex)

        def abort(code: int) -> list[CanFrame]:
            return [
                CanFrame(
                    reply_id, _SDO_HEAD.pack(0x80, index, subindex) + code.to_bytes(4, "little")
                )
            ]

        if var is None:
            return abort(_SDO_ABORT_NO_OBJECT)
        size = len(var) // 8  # type: ignore[arg-type]
        if command == 0x40:  # upload request
            if not var.readable:  # type: ignore[attr-defined]
                return abort(_SDO_ABORT_WRITE_ONLY)
            value = self._read_object(index, subindex)
            signed = value < 0
            head = 0x43 | ((4 - size) << 2)
            payload = value.to_bytes(size, "little", signed=signed).ljust(4, b"\x00")
            return [CanFrame(reply_id, _SDO_HEAD.pack(head, index, subindex) + payload)]
        if command & 0xE0 == 0x20 and command & 0x02:  # expedited download
            if not var.writable:  # type: ignore[attr-defined]
                return abort(_SDO_ABORT_READ_ONLY)
            n = 4 - ((command >> 2) & 0x3) if command & 0x01 else 4
            if n != size:
                return abort(_SDO_ABORT_LENGTH)
            signed = bool(getattr(var, "data_type", 0) in _signed_types())
            value = int.from_bytes(data[4 : 4 + n], "little", signed=signed)
            self.store.values[(index, subindex)] = value
            if index == ObjectIndex.CONTROLWORD:
                self._write_controlword(value)
            return [CanFrame(reply_id, _SDO_HEAD.pack(0x60, index, subindex) + bytes(4))]
        return abort(_SDO_ABORT_BAD_COMMAND)

    def periodic(self, t_s: float) -> list[CanFrame]:
        """Boot-up message, heartbeat, EMCYs; the RPDO timeout and heartbeat consumer."""
        frames: list[CanFrame] = []
        if self.boot_pending:
            self.boot_pending = False
            frames.append(encode_heartbeat(self.node_id, NmtState.BOOT_UP))
        if self.state is Cia402State.FAULT_REACTION_ACTIVE:
            self.state = AUTOMATIC_TRANSITIONS[self.state]
        period_ms = self.store.get(0x1017)
        if period_ms > 0 and t_s >= self.next_heartbeat_s:
            frames.append(encode_heartbeat(self.node_id, self.nmt))
            self.next_heartbeat_s = t_s + period_ms / 1000.0
        if self.state.applies_torque and self._rpdo_timed_out(t_s):
            frames += self._enter_fault(_RPDO_TIMEOUT_EMCY)
        frames += self._heartbeat_lost(t_s)
        while self._emcy_queue:
            frames.append(encode_emcy(self._emcy_queue.pop(0)))
        return frames

    def _rpdo_timed_out(self, t_s: float) -> bool:
        timer_ms = self.store.get(ObjectIndex.RPDO1_COMMUNICATION, 5)
        if timer_ms > 0:
            last = self.hw.last_command_s
            return last is not None and t_s - last > timer_ms / 1000.0
        return self.hw.watchdog_expired(t_s)

    def _enter_fault(self, emcy_code: int) -> list[CanFrame]:
        self.state = on_internal_fault(self.state)
        self.target_torque_nm = 0.0
        self.hw.actuator.reset()
        return [encode_emcy(Emcy(self.node_id, emcy_code, _ERROR_REGISTER_GENERIC))]

    def torque_demand(self, t_s: float) -> float:
        """Target torque in OPERATION ENABLED (and not timed out), else 0, N·m."""
        return self.target_torque_nm if self.power_stage_on() else 0.0

    def power_stage_on(self) -> bool:
        """In OPERATION ENABLED, NMT operational and not faulted."""
        return (
            self.state.applies_torque
            and self.nmt is NmtState.OPERATIONAL
            and self.hw.fault is DriveFault.NONE
        )

    def on_fault(self, t_s: float, fault: DriveFault) -> list[CanFrame]:
        """Raise a drive fault (FAULT + EMCY) or clear its condition (a reset is still needed)."""
        self.hw.fault = fault
        if fault is DriveFault.NONE:
            return []
        return self._enter_fault(_EMCY_CODES[fault])

    def reboot(self, t_s: float) -> list[CanFrame]:
        """Power-cycle: silent for ``boot_time_s``, then boot-up, PRE-OPERATIONAL."""
        self.hw.reset()
        self._power_on(t_s + self.boot_time_s)
        self.hw.silent_until_s = t_s + self.boot_time_s
        return []


def _signed_types() -> frozenset[int]:
    from canopen import objectdictionary  # noqa: PLC0415 - needs canopen

    return frozenset(objectdictionary.SIGNED_TYPES)
