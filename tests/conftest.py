"""Fixtures of the whole suite: hypothesis profiles and the virtual-channel leak check.

Hypothesis profiles: ``dev`` (few examples, the default) and ``ci`` (more examples, the same
ones every run, chosen when ``CI=true``); ``HYPOTHESIS_PROFILE=NAME`` picks one explicitly.
A test's own ``@settings(max_examples=...)`` still wins over the profile.
"""

import gc
import os
import queue
from collections.abc import Iterator

import can
import pytest
from can.interfaces import virtual


def pytest_configure(config: pytest.Config) -> None:
    """Register and load the hypothesis profiles (not when the hypothesis plugin is disabled:
    the SocketCAN stage runs with ``-p no:hypothesispytest`` to start faster)."""
    if not config.pluginmanager.has_plugin("hypothesispytest"):
        return
    from hypothesis import HealthCheck, settings

    # Both derive from hypothesis' defaults, not from whatever profile it picked on its own
    # (it loads its built-in "ci" profile whenever CI is set, to any value). deadline=None:
    # the suite runs in parallel (xdist) on shared machines, where a per-example deadline
    # measures the neighbours' load, not the code.
    default = settings.get_profile("default")
    settings.register_profile("dev", default, max_examples=25, deadline=None)
    settings.register_profile(
        "ci",
        default,
        max_examples=200,
        derandomize=True,
        print_blob=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    ci = os.environ.get("CI", "").lower() == "true"
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if ci else "dev"))


#: Channel → the receive queues of its open buses (python-can keeps one queue per bus).
OpenBuses = dict[object, set["queue.Queue[can.Message]"]]


def _open_buses() -> OpenBuses:
    """Open python-can ``virtual`` buses (our ``InProcessBus`` too), per channel."""
    with virtual.channels_lock:
        return {channel: set(queues) for channel, queues in virtual.channels.items()}


def _leaked(before: OpenBuses) -> OpenBuses:
    """Channel → receive queues of the buses opened since ``before`` and still open."""
    leaked = {
        channel: queues - before.get(channel, set()) for channel, queues in _open_buses().items()
    }
    return {channel: queues for channel, queues in leaked.items() if queues}


def _describe(leaked: OpenBuses) -> str:
    return ", ".join(
        sorted(f"{channel!r} ({len(queues)} bus(es))" for channel, queues in leaked.items())
    )


def _shut_down(leaked: OpenBuses) -> None:
    """Shut the leaked buses down, so that later tests start from a clean slate."""
    queues = set().union(*leaked.values())
    for obj in gc.get_objects():
        if isinstance(obj, virtual.VirtualBus) and obj.queue in queues:
            obj.shutdown()


@pytest.fixture(autouse=True)
def _no_virtual_bus_left_open() -> Iterator[None]:
    """Fail any test that leaves a python-can ``virtual`` bus open (as python-can's own
    ``test/conftest.py`` does), naming the channels; the leaked buses are then shut down.

    Buses of module- or session-scoped fixtures are opened before this fixture and closed
    after it, so they count as already open.
    """
    before = _open_buses()
    yield
    leaked = _leaked(before)
    if leaked:
        _shut_down(leaked)
        pytest.fail(f"virtual CAN channels left open: {_describe(leaked)}", pytrace=False)


@pytest.fixture(autouse=True, scope="session")
def _no_virtual_bus_left_open_at_the_end() -> Iterator[None]:
    """After the whole run (module- and session-scoped fixtures closed too), no bus is open."""
    yield
    leaked = _leaked({})
    assert not leaked, f"virtual CAN channels left open at the end of the run: {_describe(leaked)}"
