"""Operator requests as data, and the one registry that turns them into JSON and back.

Everything an operator asks of a running daemon reaches the core as a request in
:meth:`DaemonCore.tick`'s ``requests`` (the loop hands it those queued since the previous
tick); the core answers each and keeps a :class:`DeliveredRequest` per request, with its tick.
The run's shell writes them to the run folder's ``events.jsonl``
(:mod:`exohil.daemon.runlog`), and ``exohil replay`` re-delivers them at the same ticks, so a
run with operator actions replays byte for byte.

The registry (:data:`REQUEST_TYPES`): one :class:`RequestType` per kind of request, with its
JSON ``type`` name, the Python type, and the two conversions. A request's JSON form is an
object ``{"type": NAME, ...fields}``:

==========================  =================================  ============================
``type``                    Python value                       what it asks
==========================  =================================  ============================
``arm``                     ``Event.ARM``                      arm (pre-arm checks)
``stop``                    ``Event.STOP``                     ramp down, then READY
``estop``                   ``Event.ESTOP``                    latch a fault: safe stop
``reset``                   ``Event.RESET``                    leave FAULT when healthy
``acknowledge_reset``       :class:`AcknowledgeReset`          accept the next reset although
                                                               a feedback-class fault's joint
                                                               was not shown healthy
``exit``                    :class:`ExitRequest`               controlled stop, then exit
                                                               (SIGINT/SIGTERM)
``set_gain``                :class:`~exohil.controllers.live.  a live gain change within its
                            SetGain` (``key``, ``value``)      declared range (``ctl set``)
==========================  =================================  ============================

A new kind of request needs only a registry entry (its type in :data:`Request` and one
:class:`RequestType` in :data:`REQUEST_TYPES`); recording and replay go through
:func:`request_to_json` and :func:`request_from_json`. Pure: no I/O.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from exohil.controllers.live import SetGain
from exohil.errors import ExohilError
from exohil.modes import Event


class ExitRequest(NamedTuple):
    """A controlled stop and exit (the daemon's SIGINT/SIGTERM; :meth:`DaemonCore.request_exit`)."""


class AcknowledgeReset(NamedTuple):
    """The operator's explicit acknowledgement for the next reset (``exohil ctl reset
    --acknowledge``): accepted although a feedback-class fault's joint was not shown healthy."""


#: Everything :meth:`DaemonCore.tick` takes as a request.
Request = Event | ExitRequest | AcknowledgeReset | SetGain

#: The mode-table events an operator may send.
OPERATOR_EVENTS = (Event.ARM, Event.STOP, Event.ESTOP, Event.RESET)


class RequestRecordError(ExohilError):
    """A recorded request that the registry cannot read back."""


@dataclass(frozen=True, slots=True)
class RequestType:
    """One registry entry.

    Attributes:
        name: The JSON ``type``.
        matches: Whether a request value is of this kind.
        to_json: The request's fields (without ``type``), JSON-ready.
        from_json: The request from its JSON fields (raises ``ValueError`` / ``KeyError`` /
            ``TypeError`` on bad fields).
    """

    name: str
    matches: Callable[[object], bool]
    to_json: Callable[[Any], dict[str, object]]
    from_json: Callable[[Mapping[str, object]], Request]


def _no_fields(_: object) -> dict[str, object]:
    return {}


def _set_gain_from_json(data: Mapping[str, object]) -> SetGain:
    key, value = data["key"], data["value"]
    if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError("set_gain needs a string 'key' and a number 'value'")
    return SetGain(key, float(value))


def _event_type(event: Event) -> RequestType:
    return RequestType(event.value, lambda r: r is event, _no_fields, lambda _: event)


REQUEST_TYPES: tuple[RequestType, ...] = (
    *(_event_type(e) for e in OPERATOR_EVENTS),
    RequestType(
        "acknowledge_reset",
        lambda r: isinstance(r, AcknowledgeReset),
        _no_fields,
        lambda _: AcknowledgeReset(),
    ),
    RequestType("exit", lambda r: isinstance(r, ExitRequest), _no_fields, lambda _: ExitRequest()),
    RequestType(
        "set_gain",
        lambda r: isinstance(r, SetGain),
        lambda r: {"key": r.key, "value": r.value},
        _set_gain_from_json,
    ),
)


def request_name(request: Request) -> str:
    """The request's JSON ``type`` name.

    Raises:
        RequestRecordError: no registry entry takes it.
    """
    for entry in REQUEST_TYPES:
        if entry.matches(request):
            return entry.name
    raise RequestRecordError(f"no registry entry for request {request!r}")


def request_to_json(request: Request) -> dict[str, object]:
    """The request as ``{"type": NAME, ...fields}``.

    Raises:
        RequestRecordError: no registry entry takes it.
    """
    for entry in REQUEST_TYPES:
        if entry.matches(request):
            return {"type": entry.name, **entry.to_json(request)}
    raise RequestRecordError(f"no registry entry for request {request!r}")


def request_from_json(data: object) -> Request:
    """The request a ``{"type": NAME, ...}`` object records.

    Raises:
        RequestRecordError: not an object, an unknown ``type``, or bad fields (named).
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("type"), str):
        raise RequestRecordError(f"a request is an object with a 'type' string, got {data!r}")
    name = data["type"]
    for entry in REQUEST_TYPES:
        if entry.name == name:
            try:
                return entry.from_json(data)
            except (KeyError, TypeError, ValueError) as exc:
                raise RequestRecordError(f"request {name!r}: bad fields {data!r}: {exc}") from exc
    known = ", ".join(e.name for e in REQUEST_TYPES)
    raise RequestRecordError(f"unknown request type {name!r} (known: {known})")


@dataclass(frozen=True, slots=True)
class DeliveredRequest:
    """One request the core was given, and its answer.

    Attributes:
        tick: The tick that took it.
        t_s: That tick's time, s (the loop's monotonic clock).
        request: The request.
        accepted: False: refused (``message`` says why).
        message: What happened, or why not.
    """

    tick: int
    t_s: float
    request: Request
    accepted: bool
    message: str
