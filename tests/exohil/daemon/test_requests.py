"""The operator-request registry: every request kind round-trips through JSON; bad records
are refused by name; the core records every request it is given with its tick."""

import json
from collections.abc import Callable

import pytest
from daemon_support import Rig, request

from exohil.controllers.live import SetGain
from exohil.daemon.requests import (
    REQUEST_TYPES,
    AcknowledgeReset,
    ExitRequest,
    Request,
    RequestRecordError,
    request_from_json,
    request_to_json,
)
from exohil.modes import Event

EVERY_REQUEST: list[Request] = [
    Event.ARM,
    Event.STOP,
    Event.ESTOP,
    Event.RESET,
    AcknowledgeReset(),
    ExitRequest(),
    SetGain("beta[1]", 0.8),
]


@pytest.mark.parametrize("value", EVERY_REQUEST, ids=str)
def test_every_request_round_trips_through_json(value: Request) -> None:
    data = json.loads(json.dumps(request_to_json(value)))
    assert request_from_json(data) == value


def test_the_registry_names_each_kind_once_and_covers_every_request() -> None:
    names = [entry.name for entry in REQUEST_TYPES]
    assert len(names) == len(set(names))
    assert sorted(request_to_json(r)["type"] for r in EVERY_REQUEST) == sorted(names)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"type": "launch"}, "unknown request type 'launch'"),
        ({"kind": "arm"}, "an object with a 'type' string"),
        ("arm", "an object with a 'type' string"),
        ({"type": "set_gain", "key": "beta"}, "request 'set_gain': bad fields"),
        ({"type": "set_gain", "key": 1, "value": 0.8}, "request 'set_gain': bad fields"),
        ({"type": "set_gain", "key": "beta", "value": True}, "request 'set_gain': bad fields"),
    ],
)
def test_bad_records_are_refused_by_name(data: object, message: str) -> None:
    with pytest.raises(RequestRecordError, match=message):
        request_from_json(data)


def test_a_value_without_an_entry_is_refused() -> None:
    with pytest.raises(RequestRecordError, match="no registry entry"):
        request_to_json(Event.FAULT)  # type: ignore[arg-type]


def test_the_core_records_each_request_with_its_tick_and_answer(
    rig_factory: Callable[..., Rig],
) -> None:
    """Accepted and refused requests and a signal's exit are all kept, in delivery order,
    with the tick that took them."""
    rig = rig_factory()
    rig.run(300)
    stop = request(rig, Event.STOP, ticks=400)
    assert stop.result(timeout=0) == "stopping"
    refused = request(rig, Event.RESET)
    with pytest.raises(Exception, match="reset needs mode fault"):
        refused.result(timeout=0)
    rig.daemon.core.request_exit()
    rig.run(3)
    delivered = rig.daemon.core.delivered
    assert [(d.request, d.accepted) for d in delivered] == [
        (Event.STOP, True),
        (Event.RESET, False),
        (ExitRequest(), True),
    ]
    ticks = [d.tick for d in delivered]
    assert ticks == sorted(ticks) and ticks[0] >= 300
    assert rig.daemon.core.exit_requested
