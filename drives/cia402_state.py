"""The CiA 402 power state machine, as tables.

One set of tables serves both sides:

* the daemon decodes the statusword (:func:`decode_statusword`) and asks which controlword to
  send next to reach a target state (:func:`next_controlword`);
* the emulator applies a received controlword to its state (:func:`apply_controlword`), runs the
  drive-internal transitions (:data:`AUTOMATIC_TRANSITIONS`, :func:`on_internal_fault`) and
  reports :func:`statusword_for` its state.

Rules (CiA 402-2 / IEC 61800-7-201; python-canopen ``canopen/profiles/p402.py``; ros2_canopen
``canopen_402_driver``):

* The statusword bits 0, 1, 2, 3, 5, 6 encode the state (:data:`STATUSWORD_STATES`); the
  other bits are flags (:class:`StatusBits`).
* The controlword bits 0, 1, 2, 3 (and 7) encode a command (:data:`CONTROLWORD_COMMANDS`);
  "switch on" and "disable operation" are the same pattern 0b0111 and mean what the current
  state makes of them. Fault reset is the *rising edge* of bit 7; while bit 7 stays high no
  command is given. Bits 4–6 and 8–15 (halt, mode specific) are ignored here.
* A command that has no transition from the current state leaves the state unchanged.
* The planner uses the single transitions only, so the enable path is always
  0x06 → 0x07 → 0x0F; the compound "switch on + enable operation" from READY_TO_SWITCH_ON
  (transitions 3 + 4) is honoured by :func:`apply_controlword` but never planned. Drives may
  need ≥ 1 ms between edges (roboticslab-uc3m/yarp-devices#215): send one step per tick.

Pure, stdlib only.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from drives.errors import DecodeError, EncodeError

__all__ = [
    "AUTOMATIC_TRANSITIONS",
    "COMPOUND_TRANSITIONS",
    "CONTROLWORD_COMMANDS",
    "FAULT_RESET_BIT",
    "HOLD_CONTROLWORD",
    "NO_STATUS_BITS",
    "STATE_BITS_MASK",
    "STATUSWORD_STATES",
    "TRANSITIONS",
    "Cia402Command",
    "Cia402State",
    "StatusBits",
    "Transition",
    "apply_controlword",
    "decode_controlword",
    "decode_statusword",
    "next_controlword",
    "on_internal_fault",
    "statusword_for",
]

FAULT_RESET_BIT: Final = 0x0080
"""Controlword bit 7: fault reset on its rising edge."""
STATE_BITS_MASK: Final = 0x006F
"""Statusword bits that encode the state (0, 1, 2, 3, 5, 6)."""
_WORD_MAX: Final = 0xFFFF
_FLAG_BITS_MASK: Final = _WORD_MAX & ~STATE_BITS_MASK


class Cia402State(enum.Enum):
    """States of the CiA 402 power state machine."""

    NOT_READY_TO_SWITCH_ON = "not_ready_to_switch_on"
    SWITCH_ON_DISABLED = "switch_on_disabled"
    READY_TO_SWITCH_ON = "ready_to_switch_on"
    SWITCHED_ON = "switched_on"
    OPERATION_ENABLED = "operation_enabled"
    QUICK_STOP_ACTIVE = "quick_stop_active"
    FAULT_REACTION_ACTIVE = "fault_reaction_active"
    FAULT = "fault"

    @property
    def applies_torque(self) -> bool:
        """True only in OPERATION_ENABLED, where the drive follows the target torque."""
        return self is Cia402State.OPERATION_ENABLED


class Cia402Command(enum.IntEnum):
    """Controlword commands; the value is the canonical controlword that sends it."""

    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    DISABLE_OPERATION = 0x0007
    """Alias of SWITCH_ON: the same bit pattern, meaning transition 5 in OPERATION_ENABLED."""
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080
    """Sent as a rising edge of bit 7: the previous controlword must have bit 7 clear."""


class StatusBits(enum.IntFlag):
    """Statusword flag bits outside the state pattern."""

    VOLTAGE_ENABLED = 0x0010
    WARNING = 0x0080
    REMOTE = 0x0200
    TARGET_REACHED = 0x0400
    INTERNAL_LIMIT_ACTIVE = 0x0800


NO_STATUS_BITS: Final = StatusBits(0)

_S = Cia402State
_C = Cia402Command

STATUSWORD_STATES: Final[tuple[tuple[int, int, Cia402State], ...]] = (
    # (mask, value, state)
    (0x004F, 0x0000, _S.NOT_READY_TO_SWITCH_ON),
    (0x004F, 0x0040, _S.SWITCH_ON_DISABLED),
    (0x006F, 0x0021, _S.READY_TO_SWITCH_ON),
    (0x006F, 0x0023, _S.SWITCHED_ON),
    (0x006F, 0x0027, _S.OPERATION_ENABLED),
    (0x006F, 0x0007, _S.QUICK_STOP_ACTIVE),
    (0x004F, 0x000F, _S.FAULT_REACTION_ACTIVE),
    (0x004F, 0x0008, _S.FAULT),
)
"""Statusword decoding: ``statusword & mask == value`` ⇒ state (at most one entry matches)."""

CONTROLWORD_COMMANDS: Final[tuple[tuple[int, int, Cia402Command], ...]] = (
    # (mask, value, command); bit 7 must be low, the fault-reset edge is handled separately
    (0x0087, 0x0006, _C.SHUTDOWN),  # 0xxx x110
    (0x008F, 0x0007, _C.SWITCH_ON),  # 0xxx 0111 (also DISABLE_OPERATION)
    (0x008F, 0x000F, _C.ENABLE_OPERATION),  # 0xxx 1111
    (0x0082, 0x0000, _C.DISABLE_VOLTAGE),  # 0xxx xx0x
    (0x0086, 0x0002, _C.QUICK_STOP),  # 0xxx x01x
)
"""Controlword decoding with bit 7 low: exactly one entry matches every such word."""


@dataclass(frozen=True, slots=True)
class Transition:
    """One commanded transition of the state machine.

    Attributes:
        number: Transition number in CiA 402.
        source: State the command is received in.
        command: The command.
        target: State after the transition.
    """

    number: int
    source: Cia402State
    command: Cia402Command
    target: Cia402State


TRANSITIONS: Final[tuple[Transition, ...]] = (
    Transition(2, _S.SWITCH_ON_DISABLED, _C.SHUTDOWN, _S.READY_TO_SWITCH_ON),
    Transition(3, _S.READY_TO_SWITCH_ON, _C.SWITCH_ON, _S.SWITCHED_ON),
    Transition(4, _S.SWITCHED_ON, _C.ENABLE_OPERATION, _S.OPERATION_ENABLED),
    Transition(5, _S.OPERATION_ENABLED, _C.DISABLE_OPERATION, _S.SWITCHED_ON),
    Transition(6, _S.SWITCHED_ON, _C.SHUTDOWN, _S.READY_TO_SWITCH_ON),
    Transition(7, _S.READY_TO_SWITCH_ON, _C.DISABLE_VOLTAGE, _S.SWITCH_ON_DISABLED),
    Transition(7, _S.READY_TO_SWITCH_ON, _C.QUICK_STOP, _S.SWITCH_ON_DISABLED),
    Transition(8, _S.OPERATION_ENABLED, _C.SHUTDOWN, _S.READY_TO_SWITCH_ON),
    Transition(9, _S.OPERATION_ENABLED, _C.DISABLE_VOLTAGE, _S.SWITCH_ON_DISABLED),
    Transition(10, _S.SWITCHED_ON, _C.DISABLE_VOLTAGE, _S.SWITCH_ON_DISABLED),
    Transition(10, _S.SWITCHED_ON, _C.QUICK_STOP, _S.SWITCH_ON_DISABLED),
    Transition(11, _S.OPERATION_ENABLED, _C.QUICK_STOP, _S.QUICK_STOP_ACTIVE),
    Transition(12, _S.QUICK_STOP_ACTIVE, _C.DISABLE_VOLTAGE, _S.SWITCH_ON_DISABLED),
    Transition(15, _S.FAULT, _C.FAULT_RESET, _S.SWITCH_ON_DISABLED),
    Transition(16, _S.QUICK_STOP_ACTIVE, _C.ENABLE_OPERATION, _S.OPERATION_ENABLED),
)
"""Every commanded single transition; a (state, command) pair not listed changes nothing."""

COMPOUND_TRANSITIONS: Final[tuple[Transition, ...]] = (
    # "Switch on + enable operation" in READY_TO_SWITCH_ON runs transitions 3 and 4.
    Transition(4, _S.READY_TO_SWITCH_ON, _C.ENABLE_OPERATION, _S.OPERATION_ENABLED),
)
"""Transitions a drive performs but the planner never uses."""

AUTOMATIC_TRANSITIONS: Final[Mapping[Cia402State, Cia402State]] = MappingProxyType(
    {
        _S.NOT_READY_TO_SWITCH_ON: _S.SWITCH_ON_DISABLED,  # 1: after initialisation
        _S.FAULT_REACTION_ACTIVE: _S.FAULT,  # 14: after the fault reaction
    }
)
"""Drive-internal transitions (emulator side); no controlword causes them.

QUICK_STOP_ACTIVE → SWITCH_ON_DISABLED after the ramp (0x605A option codes 0–4) is also
drive-internal and depends on the option code; the emulator decides it."""

HOLD_CONTROLWORD: Final[Mapping[Cia402State, int]] = MappingProxyType(
    {
        _S.NOT_READY_TO_SWITCH_ON: _C.DISABLE_VOLTAGE,
        _S.SWITCH_ON_DISABLED: _C.DISABLE_VOLTAGE,
        _S.READY_TO_SWITCH_ON: _C.SHUTDOWN,
        _S.SWITCHED_ON: _C.SWITCH_ON,
        _S.OPERATION_ENABLED: _C.ENABLE_OPERATION,
        _S.QUICK_STOP_ACTIVE: _C.QUICK_STOP,
        _S.FAULT_REACTION_ACTIVE: _C.DISABLE_VOLTAGE,
        _S.FAULT: _C.DISABLE_VOLTAGE,
    }
)
"""A controlword that leaves each state unchanged (sent once the target is reached, or while
waiting for a drive-internal transition)."""

_NEXT: Final = MappingProxyType(
    {(t.source, t.command): t.target for t in (*TRANSITIONS, *COMPOUND_TRANSITIONS)}
)


def _plan() -> Mapping[tuple[Cia402State, Cia402State, bool], Cia402Command | None]:
    """First command of a shortest path, for every (state, target, fault reset allowed)."""
    routes: dict[tuple[Cia402State, Cia402State, bool], Cia402Command | None] = {}
    for allow_reset in (False, True):
        edges = [t for t in TRANSITIONS if allow_reset or t.command is not _C.FAULT_RESET]
        for target in Cia402State:
            # Breadth-first search backwards from the target.
            first: dict[Cia402State, Cia402Command | None] = {target: None}
            queue = deque([target])
            while queue:
                reached = queue.popleft()
                for edge in edges:
                    if edge.target is reached and edge.source not in first:
                        first[edge.source] = edge.command
                        queue.append(edge.source)
            for state in Cia402State:
                routes[(state, target, allow_reset)] = first.get(state)
    return MappingProxyType(routes)


_ROUTES: Final = _plan()


_STATUS_VALUE: Final = MappingProxyType({state: value for _, value, state in STATUSWORD_STATES})
_COMMAND_BY_NIBBLE: Final = tuple(
    next(command for mask, value, command in CONTROLWORD_COMMANDS if nibble & mask == value)
    for nibble in range(16)
)
"""Command of every controlword with bit 7 low, indexed by bits 0–3 (the only ones that count)."""


def _check_word(field: str, word: int, error: type[DecodeError | EncodeError]) -> None:
    if not 0 <= word <= _WORD_MAX:
        raise error(field, word, "must be an unsigned 16-bit word")


def decode_statusword(statusword: int) -> Cia402State:
    """Return the state a statusword reports.

    Raises:
        DecodeError: The word is not 16-bit or its state bits match no state (field
            ``"statusword"``).
    """
    _check_word("statusword", statusword, DecodeError)
    for mask, value, state in STATUSWORD_STATES:
        if statusword & mask == value:
            return state
    raise DecodeError("statusword", statusword, "state bits match no CiA 402 state")


def statusword_for(state: Cia402State, bits: StatusBits = NO_STATUS_BITS) -> int:
    """Return the statusword a drive in ``state`` reports, with flag ``bits`` set.

    Raises:
        EncodeError: ``bits`` touch the state bits (field ``"bits"``).
    """
    if int(bits) & ~_FLAG_BITS_MASK:
        raise EncodeError("bits", bits, "only statusword flag bits 4 and 7-15 may be set")
    return _STATUS_VALUE[state] | int(bits)


def decode_controlword(controlword: int, previous_controlword: int) -> Cia402Command | None:
    """Return the command a controlword gives, given the previous controlword.

    Returns:
        FAULT_RESET on a rising edge of bit 7; None while bit 7 stays high; otherwise the
        command of :data:`CONTROLWORD_COMMANDS` that matches.

    Raises:
        DecodeError: A word is not 16-bit (field ``"controlword"`` / ``"previous_controlword"``).
    """
    _check_word("controlword", controlword, DecodeError)
    _check_word("previous_controlword", previous_controlword, DecodeError)
    if controlword & FAULT_RESET_BIT:
        return None if previous_controlword & FAULT_RESET_BIT else _C.FAULT_RESET
    return _COMMAND_BY_NIBBLE[controlword & 0x000F]


def apply_controlword(
    state: Cia402State, controlword: int, previous_controlword: int
) -> Cia402State:
    """Return the state a drive in ``state`` moves to on receiving ``controlword`` (emulator).

    Raises:
        DecodeError: A word is not 16-bit.
    """
    command = decode_controlword(controlword, previous_controlword)
    if command is None:
        return state
    return _NEXT.get((state, command), state)


def on_internal_fault(state: Cia402State) -> Cia402State:
    """Return the state after the drive detects a fault (transition 13; emulator side)."""
    if state in (_S.FAULT, _S.FAULT_REACTION_ACTIVE):
        return state
    return _S.FAULT_REACTION_ACTIVE


def next_controlword(
    state: Cia402State,
    target: Cia402State,
    previous_controlword: int,
    *,
    allow_fault_reset: bool = False,
) -> int:
    """Return the controlword to send now to move a drive from ``state`` towards ``target``.

    A fault reset is an edge: if ``previous_controlword`` has bit 7 set, this returns
    DISABLE_VOLTAGE (0x0000) first so that the next call's 0x0080 is a rising edge. When no
    command applies (target reached, or waiting), returns :data:`HOLD_CONTROLWORD` of the
    state. Re-arming after a fault is the caller's explicit decision (``allow_fault_reset``).

    Raises:
        EncodeError: ``previous_controlword`` is not 16-bit.
    """
    _check_word("previous_controlword", previous_controlword, EncodeError)
    command = _ROUTES[(state, target, allow_fault_reset)]
    if command is None:
        return HOLD_CONTROLWORD[state]
    if command is _C.FAULT_RESET and previous_controlword & FAULT_RESET_BIT:
        return int(_C.DISABLE_VOLTAGE)
    return int(command)
