"""Real-time settings (``exohil/daemon/realtime.py``): a refusal names its fix; with
``daemon.realtime.require`` the daemon refuses to run without them."""

import ctypes
import ctypes.util
import os
from collections.abc import Iterator

import pytest

from exohil.daemon.params import RealtimeParams
from exohil.daemon.realtime import (
    RealtimeOutcome,
    RealtimeRefusedError,
    apply_realtime,
    require_granted,
)
from exohil.errors import ConfigError

_REFUSED_FIFO = RealtimeOutcome(
    "SCHED_FIFO priority 80", False, "Operation not permitted", "raise the rtprio limit"
)


@pytest.fixture
def restored_scheduling() -> Iterator[None]:
    """Undo what the test is granted: a pytest worker left in SCHED_FIFO with its memory
    locked would run every later test of the suite that way (as root, both are granted)."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    yield
    os.sched_setscheduler(0, policy, param)
    libc_name = ctypes.util.find_library("c")
    if libc_name:
        ctypes.CDLL(libc_name).munlockall()


@pytest.mark.usefixtures("restored_scheduling")
def test_every_refusal_says_how_to_get_it() -> None:
    """Whatever this machine grants, each refused setting carries its fix."""
    outcomes = apply_realtime(RealtimeParams(sched_fifo_priority=1, lock_memory=True))
    assert [o.setting for o in outcomes] == ["SCHED_FIFO priority 1", "mlockall"]
    for outcome in outcomes:
        if outcome.granted:
            assert outcome.describe().endswith(": granted")
        else:
            assert outcome.reason and outcome.fix
    fifo, mlock = outcomes
    if not fifo.granted:
        assert "LimitRTPRIO=" in fifo.fix and "CAP_SYS_NICE" in fifo.fix and "rtprio" in fifo.fix
    if not mlock.granted:
        assert "LimitMEMLOCK=" in mlock.fix and "CAP_IPC_LOCK" in mlock.fix


def test_require_refuses_a_refused_setting_in_one_line() -> None:
    params = RealtimeParams(sched_fifo_priority=80, require=True)
    with pytest.raises(RealtimeRefusedError) as caught:
        require_granted(params, [_REFUSED_FIFO, RealtimeOutcome("mlockall", True)])
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("daemon.realtime.require is set and the OS refused SCHED_FIFO")
    assert "raise the rtprio limit" in message and "mlockall" not in message
    require_granted(params, [RealtimeOutcome("SCHED_FIFO priority 80", True)])
    require_granted(RealtimeParams(sched_fifo_priority=80), [_REFUSED_FIFO])  # only a warning


def test_require_with_nothing_to_require_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="require"):
        RealtimeParams(require=True)
