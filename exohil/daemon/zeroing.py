"""``exohil zero --joint N``: zero one joint and write its calibration entry (the shell).

With the arm held at the config's zero pose (``drives.calibration.zero_pose_rad``, or
``--at``), the drive is read, zeroed on the drive where asked (MIT: the set-zero frame, after
which the drive is silent for about a second; CiA 402: homing method 37 on the current
position over SDO, :mod:`drives.cia402_homing`) and read again; the joint's offset is then
what makes that reading read the pose (:meth:`~exohil.calibration.JointCalibration.offset_for`,
with the file's sign and ratio), and the entry records the drive's identity (CiA 402: the
0x1018 identity object too), the date, the pose and the reading. Nothing here commands
torque: MIT drives are polled with zero commands outside motor mode, CiA 402 drives are
enabled only for the homing, which moves nothing.

The in-process emulator's drives forget a drive-side zero when the command ends (a real
drive stores it), so with it the default is to zero in the calibration only (``--no-drive-zero``
on real drives does the same): the offset then comes from the drive's own reading.
"""

import dataclasses
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import can
import canopen

from drives.cia402 import Cia402Codec
from drives.cia402_homing import (
    AFTER_HOMING,
    IDENTITY,
    POSITION_ACTUAL,
    STATUSWORD,
    HomingMethod,
    homing_outcome,
    homing_steps,
)
from drives.cia402_od import check_sequence, load_object_dictionary
from drives.cia402_startup import SdoRead, SdoWrite
from drives.errors import DecodeError
from drives.mit import MitCodec, MitCommand, MitSpecial
from exohil.app import Daemon, build_daemon
from exohil.calibration_file import (
    CalibrationFile,
    CalibrationParams,
    DriveIdentity,
    calibration_path,
    fresh_file,
    read_calibration,
    update_joint,
    utc_now,
    write_calibration,
)
from exohil.config import ExohilConfig
from exohil.daemon.identity import read_identity
from exohil.errors import ConfigError, ExohilError
from exohil.transport import Transport

T = TypeVar("T")

POLLS = 10
"""Readings averaged (median) for each position."""


class ZeroError(ExohilError):
    """A drive did not answer or refused the zeroing; the message says which and what."""


def without_calibration(cfg: ExohilConfig) -> ExohilConfig:
    """``cfg`` with no calibration applied (the bring-up commands read drive units)."""
    drives = dataclasses.replace(cfg.drives, calibration=CalibrationParams())
    return dataclasses.replace(cfg, drives=drives)


@dataclass(frozen=True, slots=True)
class ZeroResult:
    """What ``exohil zero`` did to one joint.

    Attributes:
        joint: 0-based.
        before_rad: The drive's reading at the pose before zeroing, rad (drive units).
        after_rad: Its reading after (the same without a drive-side zero).
        drive_zeroed: Whether the drive was zeroed on the drive.
        identity: The drive as the file records it.
        path: The calibration file written.
        entry_offset_rad: The joint's new offset.
    """

    joint: int
    before_rad: float
    after_rad: float
    drive_zeroed: bool
    identity: DriveIdentity
    path: Path
    entry_offset_rad: float


def _with_emulator(daemon: Daemon, body: Callable[[], T]) -> T:
    """``body()``, with the in-process emulator (if any) running in real time meanwhile."""
    runner = daemon.emulator_runner
    if runner is None:
        return body()
    stop = threading.Event()
    thread = threading.Thread(target=runner.run_realtime, args=(stop,), daemon=True)
    thread.start()
    try:
        return body()
    finally:
        stop.set()
        thread.join(timeout=2.0)


def _mit_read(transport: Transport, codec: MitCodec, joint: int, timeout_s: float) -> float:
    """The median of :data:`POLLS` position readings of ``joint`` (zero-torque polls, the
    drive outside motor mode), drive units.

    Raises:
        ZeroError: no reply within ``timeout_s``.
    """
    readings: list[float] = []
    poll = codec.encode_command(joint, MitCommand()).frame
    give_up = time.monotonic() + timeout_s
    while len(readings) < POLLS:
        if time.monotonic() > give_up:
            raise ZeroError(
                f"joint {joint + 1} (MIT drive {codec.drive_ids[joint]}): no reply within "
                f"{timeout_s:g} s"
            )
        transport.send_batch([poll])
        for frame in transport.drain(transport.clock() + 0.01, 1):
            try:
                part = codec.decode_feedback(frame)
            except DecodeError:
                continue
            if part.joint == joint and part.position_rad is not None:
                readings.append(part.position_rad)
    return statistics.median(readings)


def _mit_zero(daemon: Daemon, codec: MitCodec, joint: int, drive_zero: bool) -> tuple[float, float]:
    transport = daemon.loop.transport
    before = _mit_read(transport, codec, joint, 2.0)
    if not drive_zero:
        return before, before
    transport.send_batch([codec.encode_special(joint, MitSpecial.SET_ZERO)])
    time.sleep(0.05)
    transport.drain(transport.clock())  # the set-zero's own reply
    return before, _mit_read(transport, codec, joint, 5.0)  # silent for ~1 s meanwhile


def _sdo(node: canopen.RemoteNode, access: SdoWrite | SdoRead, where: str) -> int:
    label = f"0x{access.index:04X}:{access.subindex:02X} ({access.description})"
    try:
        if isinstance(access, SdoWrite):
            node.sdo.download(access.index, access.subindex, access.data)
            return 0
        return access.decode(node.sdo.upload(access.index, access.subindex))
    except canopen.SdoAbortedError as exc:
        raise ZeroError(f"{where}: the drive refused {label}: {exc}") from exc
    except canopen.SdoCommunicationError as exc:
        raise ZeroError(f"{where}: no SDO answer for {label}: {exc}") from exc


def _cia402_zero(
    bus: can.BusABC, codec: Cia402Codec, joint: int, drive_zero: bool, timeout_s: float
) -> tuple[float, float, str]:
    """Read (home) and read again over SDO; also the identity object."""
    node_id = codec.drive_ids[joint]
    where = f"joint {joint + 1} (node {node_id})"
    resolution = codec.drives[joint].scaling.position_resolution_rad
    network = canopen.Network()
    network.bus = bus
    network.notifier = can.Notifier(bus, network.listeners, 0.05)
    try:
        od = load_object_dictionary(node_id)
        steps = homing_steps(HomingMethod.CURRENT_POSITION, 0)
        check_sequence(od, (*steps, STATUSWORD, POSITION_ACTUAL, *IDENTITY, *AFTER_HOMING))
        node = network.add_node(node_id, od)
        node.sdo.RESPONSE_TIMEOUT = timeout_s
        ident = read_identity(node, where)
        before = _sdo(node, POSITION_ACTUAL, where) * resolution
        if not drive_zero:
            return before, before, ident
        try:
            for step in steps:
                _sdo(node, step, where)
            give_up = time.monotonic() + 2.0
            while (outcome := homing_outcome(_sdo(node, STATUSWORD, where))) is None:
                if time.monotonic() > give_up:
                    raise ZeroError(f"{where}: homing not attained within 2 s")
                time.sleep(0.01)
            if not outcome:
                raise ZeroError(f"{where}: the drive reports a homing error (statusword bit 13)")
        finally:
            for step in AFTER_HOMING:
                _sdo(node, step, where)
        return before, _sdo(node, POSITION_ACTUAL, where) * resolution, ident
    finally:
        network.notifier.stop()
        network.bus = None


def zero_joint(
    cfg: ExohilConfig,
    config_dir: Path,
    joint: int,
    at_rad: float | None,
    drive_zero: bool,
    command: str,
) -> ZeroResult:
    """Zero ``joint`` (0-based) at the pose ``at_rad`` (None: the config's zero pose) and
    write its calibration entry.

    Raises:
        ConfigError: no pose given or configured, no calibration file named, or the file is
            unreadable.
        ZeroError: a drive did not answer or refused.
        TransportError: the bus cannot be opened.
    """
    params = cfg.drives.calibration
    path = calibration_path(params, config_dir)
    if path is None:
        raise ConfigError(
            "drives.calibration.file", "names no file: say where exohil zero writes the zero"
        )
    pose = at_rad if at_rad is not None else _pose(params, joint)
    identities = cfg.drives.identities()
    cal: CalibrationFile = (
        read_calibration(path) if path.exists() else fresh_file(identities, command)
    )
    entry = cal.joints[joint]
    if not entry.drive.same_drive(identities[joint]):
        # another drive: its sign is unknown again (the transmission's ratio stays)
        cal = update_joint(
            cal, joint, command, drive=identities[joint], sign=1, sign_checked_utc=None
        )
        entry = cal.joints[joint]
    daemon = build_daemon(without_calibration(cfg), config_dir, None, monitor="read")
    codec = daemon.drives.codec
    try:
        if isinstance(codec, MitCodec):
            mit = codec
            before, after = _with_emulator(
                daemon, lambda: _mit_zero(daemon, mit, joint, drive_zero)
            )
            serial = None
        elif isinstance(codec, Cia402Codec):
            cia = codec
            timeout_s = cfg.drives.cia402.sdo_timeout_s
            bus = daemon.loop.transport.bus
            before, after, serial = _with_emulator(
                daemon, lambda: _cia402_zero(bus, cia, joint, drive_zero, timeout_s)
            )
        else:
            raise ZeroError(f"exohil zero does not know protocol {cfg.drives.protocol!r}")
    finally:
        daemon.close()
    identity = dataclasses.replace(identities[joint], serial=serial)
    offset = entry.mapping().offset_for(pose, after)
    cal = update_joint(
        cal,
        joint,
        command,
        drive=identity,
        offset_rad=offset,
        zeroed_utc=utc_now(),
        zero_pose_rad=pose,
        zero_drive_rad=after,
    )
    write_calibration(path, cal)
    return ZeroResult(joint, before, after, drive_zero, identity, path, offset)


def _pose(params: CalibrationParams, joint: int) -> float:
    if params.zero_pose_rad is None:
        raise ConfigError(
            "drives.calibration.zero_pose_rad",
            "not set: give the joint's angle at the zero pose with --at RAD",
        )
    return params.zero_pose_rad[joint]
