"""Helpers of the sim_bus tests: configs on a private virtual bus and a lockstep rig.

Every emulator is built the way the composition root builds it: a small YAML that extends
``config/vcan.yaml``, moved onto python-can's ``virtual`` interface with a channel no other test
uses, then :func:`exohil.protocols.build_codec`, :func:`sim_bus.config.parse_emulator` and
:func:`sim_bus.factory.build_emulator`.

A :class:`Rig` is the daemon side (a :class:`~exohil.transport.Transport` and the codec) and
the emulator behind a :class:`~sim_bus.bus_runner.BusRunner`, on one virtual channel, driven in
lockstep: send a tick's frames, ``runner.service(dt)``, take what came back. The virtual bus
delivers synchronously, so a drain with a deadline already past takes every reply of the tick
without waiting.
"""

import dataclasses
import itertools
import math
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path

import yaml

from drives.frame import CanFrame
from drives.mit import MitCodec, MitReply, MitSpecial
from exohil.config import ExohilConfig, load_config
from exohil.plant import PlantState
from exohil.protocols import build_codec
from exohil.transport import Transport, open_bus
from sim_bus.bus_runner import BusRunner
from sim_bus.config import parse_emulator
from sim_bus.emulator import PlantEmulator
from sim_bus.factory import build_emulator
from sim_bus.mit_drive import MitEmulatedDrive

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO_ROOT / "config"
VCAN_YAML = CONFIG_DIR / "vcan.yaml"
CHANNEL_PREFIX = "simbus-"
"""Every virtual channel these tests open starts with this (the leak check looks for it)."""
TICK_S = 0.001
"""Lockstep control period, s (the scenario's 1 kHz)."""

_counter = itertools.count()


def unique_channel() -> str:
    """A virtual channel name no other test (or hypothesis example) uses."""
    return f"{CHANNEL_PREFIX}{uuid.uuid4().hex[:8]}-{next(_counter)}"


def write_config(
    folder: Path,
    channel: str,
    emulator: dict[str, object] | None = None,
    **sections: object,
) -> Path:
    """Write a config extending ``config/vcan.yaml`` on the virtual bus ``channel``.

    Args:
        folder: Where to write it.
        channel: Virtual channel name.
        emulator: Overrides of the ``emulator:`` section (deep-merged by ``extends``).
        sections: Further top-level overrides (``drives=...``, ``scenario=...``); ``bus=``
            is merged into the virtual-bus section.
    """
    bus = sections.pop("bus", {})
    assert isinstance(bus, dict)
    data: dict[str, object] = {
        "extends": str(VCAN_YAML),
        "bus": {"interface": "virtual", "channel": channel, **bus},
        **sections,
    }
    if emulator is not None:
        data["emulator"] = emulator
    path = folder / f"{channel}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def load_rig_config(
    folder: Path, emulator: dict[str, object] | None = None, **sections: object
) -> tuple[ExohilConfig, MitCodec]:
    """Load a fresh virtual-bus config and build its codec."""
    cfg = load_config(write_config(folder, unique_channel(), emulator, **sections))
    codec = build_codec(cfg.drives, CONFIG_DIR)
    assert isinstance(codec, MitCodec)
    return cfg, codec


class Rig:
    """Daemon-side transport and codec, and the emulator behind a bus runner, in lockstep.

    Attributes:
        cfg: The configuration.
        codec: The MIT codec (both sides use it).
        emulator: The plant emulator.
        runner: Its bus shell.
        transport: The daemon's transport (filtered to the reply id, as the daemon opens it).
        state_at_reply: True plant state at the start of the last tick, i.e. when the drives
            sampled the replies of that tick (zero link latency).
    """

    def __init__(self, cfg: ExohilConfig, codec: MitCodec, channel: str | None = None) -> None:
        bus_params = cfg.bus if channel is None else dataclasses.replace(cfg.bus, channel=channel)
        sc = cfg.scenario
        self.cfg = cfg
        self.codec = codec
        self.emulator: PlantEmulator = build_emulator(
            codec,
            MitEmulatedDrive.from_params,
            parse_emulator(cfg.emulator),
            cfg.arm,
            cfg.plant,
            sc.initial_position_rad,
            sc.initial_velocity_rad_s,
        )
        self._emulator_bus = open_bus(bus_params, codec.command_ids)
        try:
            self.transport = Transport.open(bus_params, codec.feedback_ids)
        except Exception:
            self._emulator_bus.shutdown()
            raise
        self.runner = BusRunner(self.emulator, self._emulator_bus)
        self.state_at_reply: PlantState = self.emulator.state

    def tick(self, frames: Sequence[CanFrame] = ()) -> list[CanFrame]:
        """Send ``frames``, advance the emulator one tick, return every frame it sent back."""
        self.transport.send_batch(frames)
        self.state_at_reply = self.emulator.state
        self.runner.service(TICK_S)
        return self.transport.drain(self.transport.clock())

    def special(self, special: MitSpecial, joints: Sequence[int] = (0, 1)) -> list[CanFrame]:
        """One tick carrying ``special`` to each of ``joints``."""
        return self.tick([self.codec.encode_special(j, special) for j in joints])

    def torques(self, torques_nm: Sequence[float]) -> list[CanFrame]:
        """One tick carrying a pure torque command to both joints."""
        batch = self.codec.encode_torques(torques_nm)
        assert not batch.clamped
        return self.tick(batch.frames)

    def idle(self, ticks: int) -> list[CanFrame]:
        """Advance ``ticks`` ticks sending nothing; return everything received meanwhile."""
        received: list[CanFrame] = []
        for _ in range(ticks):
            received += self.tick()
        return received

    def by_joint(self, frames: Sequence[CanFrame]) -> list[list[MitReply]]:
        """Decode replies and sort them by joint (raises on a frame that is no reply)."""
        replies: list[list[MitReply]] = [[], []]
        for frame in frames:
            reply = self.codec.decode_reply(frame)
            replies[self.codec.joint_of(reply.driver_id)].append(reply)
        return replies

    def close(self) -> None:
        """Shut both buses down (safe to call twice)."""
        self.transport.shutdown()
        self._emulator_bus.shutdown()


RigFactory = Callable[..., Rig]
"""The ``make_rig`` fixture: ``make_rig(emulator={...}, **sections) -> Rig``."""


def lsb(codec: MitCodec, joint: int, field: str) -> float:
    """One codec LSB of a reply field (``position_rad``, ``velocity_rad_s``, ``torque_nm``)."""
    ranges = codec.drives[joint].ranges
    if field == "position_rad":
        return ranges.position_rad.resolution(16)
    if field == "velocity_rad_s":
        return ranges.velocity_rad_s.resolution(12)
    return ranges.reply_torque_nm.resolution(12)


def count_rad(cfg: ExohilConfig) -> float:
    """One encoder count, rad."""
    return 2.0 * math.pi / parse_emulator(cfg.emulator).drive.encoder_counts_per_rev
