"""The manual workflow of the hardware templates, rehearsed on the emulated human arm.

``config/emulated_human_arm_manual.yaml``: ``auto_arm: false`` and a person holding the arm
(``emulator.support``). In lockstep (simulated time): start, wait in READY (``ctl status``
as the control socket answers it), ``ctl arm``, run, ``ctl stop``, READY again; no fault on
the way, the person lets go while the drives carry the arm and holds it again after the stop.
Without the person the same wait in READY ends in a velocity fault, as the issue found.
"""

import uuid
from pathlib import Path

import pytest
import yaml
from daemon_support import CONFIG_DIR, SimClock

from exohil.app import Daemon, build_daemon
from exohil.config import load_config
from exohil.daemon.ctl import status
from exohil.modes import Event, Mode

RATE_HZ = 1000


def _daemon(tmp_path: Path, support: bool) -> tuple[Daemon, SimClock]:
    path = tmp_path / "manual.yaml"
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / "emulated_human_arm_manual.yaml"),
        "bus": {"interface": "virtual", "channel": f"manual-{uuid.uuid4().hex[:8]}"},
        "daemon": {"control_socket": None},
    }
    if not support:
        data["emulator"] = {"support": {"enabled": False}}
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    clock = SimClock()
    return build_daemon(load_config(path), CONFIG_DIR, None, clock, clock.wait), clock


def _request(daemon: Daemon, event: Event) -> str:
    future = daemon.loop.request(event)
    daemon.loop.run(max_ticks=2)
    return future.result(timeout=0)


def _true_q(daemon: Daemon) -> tuple[float, float]:
    assert daemon.emulator_runner is not None
    x = daemon.emulator_runner.emulator.state
    return (x.q1_rad, x.q2_rad)


@pytest.mark.slow
def test_start_check_arm_run_stop_on_the_held_arm(tmp_path: Path) -> None:
    daemon, _ = _daemon(tmp_path, support=True)
    assert daemon.emulator_runner is not None
    emulator = daemon.emulator_runner.emulator
    try:
        start = _true_q(daemon)
        daemon.loop.run(max_ticks=2 * RATE_HZ)  # discovery, then 2 s waiting in READY
        report = status(daemon)
        assert report["mode"] == "ready" and report["faults"] == [], report
        moved = [abs(a - b) for a, b in zip(_true_q(daemon), start, strict=True)]
        assert max(moved) < 0.02, f"the held arm moved {moved} rad while undriven"
        assert emulator.support.holding(0) and emulator.support.holding(1)

        assert _request(daemon, Event.ARM) == "armed"
        daemon.loop.run(max_ticks=4 * RATE_HZ)
        core = daemon.core
        assert core.mode is Mode.ARMED and core.faults == [], core.faults
        assert not emulator.support.holding(0) and not emulator.support.holding(1)
        last = core.last
        assert last is not None and last.reference is not None
        wanted = (last.reference.q1_rad, last.reference.q2_rad)
        errors = [abs(r - f.position_rad) for r, f in zip(wanted, last.feedback, strict=True)]
        assert max(errors) < 0.05, f"tracking error {errors} rad with the drives carrying the arm"

        assert _request(daemon, Event.STOP) == "stopping"
        stopped = _true_q(daemon)
        daemon.loop.run(max_ticks=RATE_HZ)
        assert core.mode is Mode.READY and core.faults == [], core.faults
        assert emulator.support.holding(0) and emulator.support.holding(1)
        # caught moving: the hands' spring and the joints' friction settle it near there
        daemon.loop.run(max_ticks=2 * RATE_HZ)
        drift = [abs(a - b) for a, b in zip(_true_q(daemon), stopped, strict=True)]
        assert max(drift) < 0.15, f"the arm moved {drift} rad in the person's hands"
        x = emulator.state
        assert abs(x.w1_rad_s) < 0.01 and abs(x.w2_rad_s) < 0.01, x
        assert status(daemon)["mode"] == "ready"
    finally:
        daemon.close()


@pytest.mark.slow
def test_without_the_person_the_undriven_arm_falls_into_a_fault(tmp_path: Path) -> None:
    daemon, _ = _daemon(tmp_path, support=False)
    try:
        daemon.loop.run(max_ticks=3 * RATE_HZ)
        assert daemon.core.mode is Mode.FAULT
        assert daemon.core.faults, "the falling arm tripped nothing"
    finally:
        daemon.close()


def test_nobody_to_move_the_arm_is_a_clear_error() -> None:
    from exohil.protocols import configure_drives
    from sim_bus.control import ControlError, apply_command

    cfg = load_config(CONFIG_DIR / "emulated_human_arm.yaml")
    emulator = configure_drives(cfg.drives, CONFIG_DIR).emulator(cfg)
    with pytest.raises(ControlError, match=r"emulator\.support\.enabled is false"):
        apply_command(emulator, {"fault": "hand", "joint": 2, "delta_rad": 0.3})
