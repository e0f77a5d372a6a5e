"""CiA 402 power state machine: statusword table, controlword commands, transitions, planner."""

from __future__ import annotations

import pytest

from drives.cia402_state import (
    AUTOMATIC_TRANSITIONS,
    CONTROLWORD_COMMANDS,
    HOLD_CONTROLWORD,
    STATUSWORD_STATES,
    TRANSITIONS,
    Cia402Command,
    Cia402State,
    StatusBits,
    apply_controlword,
    decode_controlword,
    decode_statusword,
    next_controlword,
    on_internal_fault,
    statusword_for,
)
from drives.errors import DecodeError, EncodeError

S = Cia402State
C = Cia402Command

# (statusword, state): the (mask, value) table of CiA 402 with typical flag bits set —
# 0x0200 remote, 0x0010 voltage enabled, 0x0080 warning, 0x0400 target reached.
STATUSWORD_VECTORS = [
    (0x0000, S.NOT_READY_TO_SWITCH_ON),
    (0x0200, S.NOT_READY_TO_SWITCH_ON),
    (0x0040, S.SWITCH_ON_DISABLED),
    (0x0250, S.SWITCH_ON_DISABLED),
    (0x0060, S.SWITCH_ON_DISABLED),  # bit 5 is not in the 0x4F mask
    (0x0021, S.READY_TO_SWITCH_ON),
    (0x0231, S.READY_TO_SWITCH_ON),
    (0x0023, S.SWITCHED_ON),
    (0x0233, S.SWITCHED_ON),
    (0x0027, S.OPERATION_ENABLED),
    (0x0237, S.OPERATION_ENABLED),
    (0x06B7, S.OPERATION_ENABLED),
    (0x0007, S.QUICK_STOP_ACTIVE),
    (0x0217, S.QUICK_STOP_ACTIVE),
    (0x000F, S.FAULT_REACTION_ACTIVE),
    (0x021F, S.FAULT_REACTION_ACTIVE),
    (0x0008, S.FAULT),
    (0x0218, S.FAULT),
    (0x0238, S.FAULT),
]


@pytest.mark.parametrize(("statusword", "state"), STATUSWORD_VECTORS)
def test_decode_statusword_golden(statusword: int, state: Cia402State) -> None:
    assert decode_statusword(statusword) is state


@pytest.mark.parametrize("statusword", [0x0001, 0x0003, 0x0041, 0x0025, 0x004F, 0x10000, -1])
def test_decode_statusword_rejects(statusword: int) -> None:
    with pytest.raises(DecodeError) as info:
        decode_statusword(statusword)
    assert info.value.field == "statusword"


def test_statusword_table_is_unambiguous() -> None:
    """Exhaustive over all 16-bit words: at most one state matches."""
    for word in range(0x10000):
        matches = [state for mask, value, state in STATUSWORD_STATES if word & mask == value]
        assert len(matches) <= 1, hex(word)


@pytest.mark.parametrize("state", list(Cia402State))
def test_statusword_for_every_state(state: Cia402State) -> None:
    assert decode_statusword(statusword_for(state)) is state
    flags = StatusBits.REMOTE | StatusBits.VOLTAGE_ENABLED | StatusBits.WARNING
    assert decode_statusword(statusword_for(state, flags)) is state
    assert statusword_for(state, flags) & flags == flags


def test_statusword_for_rejects_state_bits() -> None:
    with pytest.raises(EncodeError) as info:
        statusword_for(S.FAULT, StatusBits(0x0001))
    assert info.value.field == "bits"


# (controlword, previous controlword, command).
CONTROLWORD_VECTORS = [
    (0x0006, 0x0000, C.SHUTDOWN),
    (0x000E, 0x0000, C.SHUTDOWN),
    (0x0007, 0x0000, C.SWITCH_ON),
    (0x000F, 0x0000, C.ENABLE_OPERATION),
    (0x010F, 0x0000, C.ENABLE_OPERATION),  # halt bit 8 ignored
    (0x0000, 0x0000, C.DISABLE_VOLTAGE),
    (0x0001, 0x000F, C.DISABLE_VOLTAGE),
    (0x0002, 0x000F, C.QUICK_STOP),
    (0x000B, 0x000F, C.QUICK_STOP),
    (0x0080, 0x0000, C.FAULT_RESET),  # rising edge of bit 7
    (0x008F, 0x000F, C.FAULT_RESET),
    (0x0080, 0x0080, None),  # bit 7 held high: no command
    (0x0086, 0x0080, None),
]


@pytest.mark.parametrize(("word", "previous", "command"), CONTROLWORD_VECTORS)
def test_decode_controlword_golden(word: int, previous: int, command: Cia402Command | None) -> None:
    assert decode_controlword(word, previous) is command


def test_controlword_table_is_exhaustive_and_unambiguous() -> None:
    for word in range(0x80):
        matches = [cmd for mask, value, cmd in CONTROLWORD_COMMANDS if word & mask == value]
        assert len(matches) == 1, hex(word)
        assert decode_controlword(word, 0) is matches[0]


@pytest.mark.parametrize(("word", "previous"), [(0x10000, 0), (-1, 0), (0, 0x10000)])
def test_decode_controlword_rejects(word: int, previous: int) -> None:
    with pytest.raises(DecodeError):
        decode_controlword(word, previous)


# The enable path and fault reset, as (state, controlword, previous, next state).
TRANSITION_VECTORS = [
    (S.SWITCH_ON_DISABLED, 0x0006, 0x0000, S.READY_TO_SWITCH_ON),  # 2
    (S.READY_TO_SWITCH_ON, 0x0007, 0x0006, S.SWITCHED_ON),  # 3
    (S.SWITCHED_ON, 0x000F, 0x0007, S.OPERATION_ENABLED),  # 4
    (S.OPERATION_ENABLED, 0x000F, 0x000F, S.OPERATION_ENABLED),  # hold
    (S.OPERATION_ENABLED, 0x0007, 0x000F, S.SWITCHED_ON),  # 5
    (S.SWITCHED_ON, 0x0006, 0x0007, S.READY_TO_SWITCH_ON),  # 6
    (S.READY_TO_SWITCH_ON, 0x0000, 0x0006, S.SWITCH_ON_DISABLED),  # 7
    (S.OPERATION_ENABLED, 0x0006, 0x000F, S.READY_TO_SWITCH_ON),  # 8
    (S.OPERATION_ENABLED, 0x0000, 0x000F, S.SWITCH_ON_DISABLED),  # 9
    (S.SWITCHED_ON, 0x0002, 0x0007, S.SWITCH_ON_DISABLED),  # 10
    (S.OPERATION_ENABLED, 0x0002, 0x000F, S.QUICK_STOP_ACTIVE),  # 11
    (S.QUICK_STOP_ACTIVE, 0x0000, 0x0002, S.SWITCH_ON_DISABLED),  # 12
    (S.QUICK_STOP_ACTIVE, 0x000F, 0x0002, S.OPERATION_ENABLED),  # 16
    (S.FAULT, 0x0080, 0x0000, S.SWITCH_ON_DISABLED),  # 15, rising edge
    (S.FAULT, 0x0080, 0x0080, S.FAULT),  # no edge, no reset
    (S.FAULT, 0x000F, 0x0000, S.FAULT),  # only a fault reset leaves FAULT
    (S.FAULT_REACTION_ACTIVE, 0x0080, 0x0000, S.FAULT_REACTION_ACTIVE),
    (S.READY_TO_SWITCH_ON, 0x000F, 0x0006, S.OPERATION_ENABLED),  # compound 3 + 4
    (S.SWITCH_ON_DISABLED, 0x000F, 0x0000, S.SWITCH_ON_DISABLED),  # not applicable
    (S.OPERATION_ENABLED, 0x0080, 0x000F, S.OPERATION_ENABLED),  # reset edge outside FAULT
]


@pytest.mark.parametrize(("state", "word", "previous", "expected"), TRANSITION_VECTORS)
def test_apply_controlword(state: Cia402State, word: int, previous: int, expected: S) -> None:
    assert apply_controlword(state, word, previous) is expected


def test_every_listed_transition_is_applied() -> None:
    for transition in TRANSITIONS:
        assert apply_controlword(transition.source, transition.command, 0) is transition.target


@pytest.mark.parametrize("state", list(Cia402State))
def test_hold_controlword_holds(state: Cia402State) -> None:
    word = HOLD_CONTROLWORD[state]
    assert apply_controlword(state, word, word) is state


def test_automatic_and_fault_transitions() -> None:
    assert AUTOMATIC_TRANSITIONS[S.NOT_READY_TO_SWITCH_ON] is S.SWITCH_ON_DISABLED
    assert AUTOMATIC_TRANSITIONS[S.FAULT_REACTION_ACTIVE] is S.FAULT
    assert on_internal_fault(S.OPERATION_ENABLED) is S.FAULT_REACTION_ACTIVE
    assert on_internal_fault(S.FAULT) is S.FAULT
    assert on_internal_fault(S.FAULT_REACTION_ACTIVE) is S.FAULT_REACTION_ACTIVE
    assert S.OPERATION_ENABLED.applies_torque
    assert not S.QUICK_STOP_ACTIVE.applies_torque


@pytest.mark.parametrize(
    ("state", "target", "allow_reset", "expected"),
    [
        (S.SWITCH_ON_DISABLED, S.OPERATION_ENABLED, False, C.SHUTDOWN),
        (S.READY_TO_SWITCH_ON, S.OPERATION_ENABLED, False, C.SWITCH_ON),  # never the compound
        (S.SWITCHED_ON, S.OPERATION_ENABLED, False, C.ENABLE_OPERATION),
        (S.OPERATION_ENABLED, S.OPERATION_ENABLED, False, None),
        (S.QUICK_STOP_ACTIVE, S.OPERATION_ENABLED, False, C.ENABLE_OPERATION),
        (S.FAULT, S.OPERATION_ENABLED, False, None),
        (S.FAULT, S.OPERATION_ENABLED, True, C.FAULT_RESET),
        (S.FAULT_REACTION_ACTIVE, S.OPERATION_ENABLED, True, None),
        (S.NOT_READY_TO_SWITCH_ON, S.OPERATION_ENABLED, True, None),
        (S.OPERATION_ENABLED, S.SWITCH_ON_DISABLED, False, C.DISABLE_VOLTAGE),
        (S.OPERATION_ENABLED, S.SWITCHED_ON, False, C.DISABLE_OPERATION),
        (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE, False, C.QUICK_STOP),
    ],
)
def test_next_controlword_takes_a_shortest_path(
    state: Cia402State, target: Cia402State, allow_reset: bool, expected: C | None
) -> None:
    """The first command of a shortest path; None (target reached, or waiting) holds."""
    word = HOLD_CONTROLWORD[state] if expected is None else int(expected)
    assert next_controlword(state, target, 0, allow_fault_reset=allow_reset) == word


def test_daemon_and_emulator_reach_operation_enabled_from_fault() -> None:
    """Closed loop over the tables: one controlword per tick, the emulator applies it."""
    state, previous = S.FAULT, 0x0080  # the last word had bit 7 high: an edge is needed
    sent = []
    for _ in range(10):
        word = next_controlword(state, S.OPERATION_ENABLED, previous, allow_fault_reset=True)
        sent.append(word)
        state = apply_controlword(state, word, previous)
        previous = word
        if state is S.OPERATION_ENABLED:
            break
    assert sent == [0x0000, 0x0080, 0x0006, 0x0007, 0x000F]
    assert state is S.OPERATION_ENABLED
    assert next_controlword(state, S.OPERATION_ENABLED, previous) == 0x000F


def test_next_controlword_holds_in_fault_without_permission() -> None:
    assert next_controlword(S.FAULT, S.OPERATION_ENABLED, 0x000F) == 0x0000
    assert next_controlword(S.FAULT_REACTION_ACTIVE, S.OPERATION_ENABLED, 0) == 0x0000
    assert next_controlword(S.OPERATION_ENABLED, S.SWITCH_ON_DISABLED, 0x000F) == 0x0000
    with pytest.raises(EncodeError) as info:
        next_controlword(S.FAULT, S.OPERATION_ENABLED, 0x10000)
    assert info.value.field == "previous_controlword"
