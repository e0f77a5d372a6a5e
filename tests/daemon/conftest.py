"""A lockstep rig: the daemon and the in-process emulator on a virtual bus, in simulated time.

The daemon's own loop (``ControlLoop``) runs with a simulated clock; a passive tap on the same
virtual channel records every frame that went onto the bus, tick by tick, so tests assert on
what the drives actually received.
"""

import itertools
import re
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import pytest
import yaml

from drives.frame import CanFrame
from drives.mit import MitCodec, recognise_special
from exohil.config import ExohilConfig, load_config
from exohil.daemon.app import Daemon, build_daemon
from exohil.daemon.loop import ControlLoop
from exohil.daemon.recorder import TraceRecorder
from exohil.transport import from_message

REPO = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO / "config"
_ids = itertools.count()


def load_targets() -> dict[str, tuple[int | None, int | None]]:
    """The targets table of docs/safety.md: fault → (detection ticks, reaction ticks)."""
    table: dict[str, tuple[int | None, int | None]] = {}
    text = (REPO / "docs" / "safety.md").read_text(encoding="utf-8")
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and re.fullmatch(r"[a-z_]+", cells[0]):
            det = int(cells[2]) if cells[2].isdigit() else None
            rea = int(cells[3]) if cells[3].isdigit() else None
            table[cells[0]] = (det, rea)
    return table


TARGETS = load_targets()


class SimClock:
    """Simulated monotonic time; ``wait`` jumps to the deadline (plus any injected delay)."""

    def __init__(self) -> None:
        self.now = 0.0
        self.extra_delay_s = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, deadline: float, clock: Callable[[], float], stop: object) -> None:
        self.now = max(self.now, deadline) + self.extra_delay_s


@dataclass
class TickFrames:
    """What went onto the bus during one tick."""

    tick: int
    mode: str
    commands: dict[int, tuple[float, float]] = field(default_factory=dict)
    specials: list[tuple[int, int]] = field(default_factory=list)
    replies: list[CanFrame] = field(default_factory=list)


@dataclass
class Rig:
    """The daemon, its emulator, the tap and the per-tick record."""

    daemon: Daemon
    clock: SimClock
    tap: can.BusABC
    codec: MitCodec
    ticks: list[TickFrames] = field(default_factory=list)
    actions: dict[int, Callable[["Rig"], None]] = field(default_factory=dict)
    recorder: TraceRecorder = field(default_factory=TraceRecorder)

    @property
    def loop(self) -> ControlLoop:
        return self.daemon.loop

    @property
    def emulator(self):  # type: ignore[no-untyped-def]
        assert self.daemon.emulator_runner is not None
        return self.daemon.emulator_runner.emulator

    def _on_tick(self, loop: ControlLoop) -> None:
        self.recorder.record(loop.core)
        self._record(loop.tick_index)
        action = self.actions.get(loop.tick_index)
        if action is not None:
            action(self)

    def _record(self, tick: int) -> None:
        record = TickFrames(tick, self.loop.core.mode.value)
        while (msg := self.tap.recv(timeout=0.0)) is not None:
            if msg.is_error_frame:
                continue
            frame = from_message(msg)
            if frame.arbitration_id in self.codec.command_ids:
                joint = self.codec.joint_of(frame.arbitration_id)
                special = recognise_special(frame.data) if len(frame.data) == 8 else None
                if special is not None:
                    record.specials.append((joint, int(special)))
                else:
                    cmd = self.codec.decode_request(frame).payload
                    record.commands[joint] = (cmd.torque_nm, cmd.kd_nm_s_per_rad)  # type: ignore[union-attr]
            else:
                record.replies.append(frame)
        self.ticks.append(record)

    def run(self, max_ticks: int) -> None:
        """Run up to ``max_ticks``; frames sent on closing are recorded as one more tick."""
        self.loop.on_tick = self._on_tick
        self.loop.run(max_ticks=max_ticks)
        self._record(self.loop.tick_index + 1)

    def run_more(self, ticks: int) -> None:
        self.run(ticks)

    def first_fault_tick(self) -> int:
        assert self.daemon.core.faults, "no fault was latched"
        return self.daemon.core.faults[0].tick

    @property
    def torque_lsb_nm(self) -> float:
        """One MIT command-torque LSB (a commanded 0 N·m decodes to within it)."""
        return max(d.ranges.command_torque_nm.resolution(12) for d in self.codec.drives)

    def is_safe(self, rec: TickFrames) -> bool:
        """Every joint commanded zero torque (within one LSB) in this tick."""
        lsb = self.torque_lsb_nm
        return len(rec.commands) == 2 and all(abs(t) <= lsb for t, _ in rec.commands.values())

    def safe_tick_after(self, tick: int) -> int:
        """First tick > ``tick`` whose bus frames carry zero torque to every joint."""
        for rec in self.ticks:
            if rec.tick > tick and self.is_safe(rec):
                return rec.tick
        raise AssertionError("safe torque never reached the bus")


def make_config(tmp: Path, overrides: dict[str, object] | None = None) -> ExohilConfig:
    """config/emulated.yaml on a fresh virtual channel, with ``overrides`` deep-merged."""
    channel = f"daemon-{uuid.uuid4().hex[:8]}-{next(_ids)}"
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / "emulated.yaml"),
        "bus": {"interface": "virtual", "channel": channel},
    }
    daemon = dict(overrides.pop("daemon", {})) if overrides and "daemon" in overrides else {}
    data["daemon"] = {"control_socket": None, **daemon}
    data.update(overrides or {})
    path = tmp / f"{channel}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return load_config(path)


@pytest.fixture
def rig_factory(tmp_path: Path) -> Iterator[Callable[..., Rig]]:
    """Builds rigs; shuts every bus down at the end of the test."""
    made: list[Rig] = []

    def factory(overrides: dict[str, object] | None = None, duration_s: float | None = None) -> Rig:
        cfg = make_config(tmp_path, dict(overrides or {}))
        clock = SimClock()
        daemon = build_daemon(cfg, CONFIG_DIR, duration_s, clock, clock.wait)
        tap = can.Bus(interface="virtual", channel=cfg.bus.channel, ignore_config=True)
        codec = daemon.core.session.codec
        assert isinstance(codec, MitCodec)
        rig = Rig(daemon, clock, tap, codec)
        made.append(rig)
        return rig

    yield factory
    for rig in made:
        rig.daemon.close()
        rig.tap.shutdown()
