"""The daemon's modes and transitions, as one table.

=============  =========================================================================
mode           what the drives get
=============  =========================================================================
CONFIGURED     nothing yet (bus open, drives not contacted)
DISCOVERING    polls: every drive must answer within ``daemon.discovery_timeout_s``
READY          disabled (MIT: motor mode off, zero-torque polls); healthy, may be armed
ARMED          enabled; the controller's torque through the supervisor
STOPPING       enabled; torque ramped to zero over ``daemon.stop_ramp_s``, then disabled
FAULT          safe stop: zero torque with damping, then disabled; latched until RESET
STOPPED        disabled; the daemon is exiting
=============  =========================================================================

Guards (checked by the daemon before it asks for the transition): ARM needs the pre-arm
checks (positions inside the soft limits, no drive fault, fresh feedback from every drive);
RESET needs the fault conditions to have cleared. Re-arming always starts from zero torque.
"""

import enum
from typing import Final

from exohil.errors import ExohilError


class Mode(enum.Enum):
    """Daemon modes."""

    CONFIGURED = "configured"
    DISCOVERING = "discovering"
    READY = "ready"
    ARMED = "armed"
    STOPPING = "stopping"
    FAULT = "fault"
    STOPPED = "stopped"


class Event(enum.Enum):
    """What moves the daemon from one mode to another."""

    START = "start"
    DISCOVERED = "discovered"
    ARM = "arm"
    STOP = "stop"
    RAMP_DONE = "ramp_done"
    FAULT = "fault"
    ESTOP = "estop"
    RESET = "reset"
    SHUTDOWN = "shutdown"


class TransitionError(ExohilError):
    """An event that is not allowed in the current mode (e.g. ARM while in FAULT)."""


_ACTIVE: Final = (Mode.DISCOVERING, Mode.READY, Mode.ARMED, Mode.STOPPING)

TRANSITIONS: Final[dict[tuple[Mode, Event], Mode]] = {
    (Mode.CONFIGURED, Event.START): Mode.DISCOVERING,
    (Mode.DISCOVERING, Event.DISCOVERED): Mode.READY,
    (Mode.READY, Event.ARM): Mode.ARMED,
    (Mode.ARMED, Event.STOP): Mode.STOPPING,
    (Mode.STOPPING, Event.RAMP_DONE): Mode.READY,
    (Mode.READY, Event.STOP): Mode.READY,
    (Mode.STOPPING, Event.STOP): Mode.STOPPING,
    (Mode.FAULT, Event.RESET): Mode.READY,
    **{(m, Event.FAULT): Mode.FAULT for m in (*_ACTIVE, Mode.FAULT)},
    **{(m, Event.ESTOP): Mode.FAULT for m in (*_ACTIVE, Mode.FAULT)},
    **{(m, Event.SHUTDOWN): Mode.STOPPED for m in (Mode.CONFIGURED, *_ACTIVE, Mode.FAULT)},
}

#: Modes in which the drives are enabled (apply torque).
ENABLED_MODES: Final = frozenset((Mode.ARMED, Mode.STOPPING))


def transition(mode: Mode, event: Event) -> Mode:
    """The mode after ``event`` in ``mode``.

    Raises:
        TransitionError: the table has no such transition.
    """
    try:
        return TRANSITIONS[(mode, event)]
    except KeyError:
        raise TransitionError(f"{event.value} is not allowed in mode {mode.value}") from None
