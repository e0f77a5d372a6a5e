"""The run's metrics per armed segment: a stop and a re-arm make two segments, each measured
from its own reference start, and together they are the whole run's armed ticks."""

from collections.abc import Callable

import pytest
from daemon_support import Rig

from exohil.daemon.recorder import MetricsRecorder
from exohil.metrics import StreamingMetrics
from exohil.modes import Event


def test_a_stop_and_a_re_arm_make_two_segments(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory()
    core = rig.daemon.core
    recorder = MetricsRecorder(StreamingMetrics(core.dt_s, rig.daemon.cfg.metrics))
    rig.actions[600] = lambda r: r.daemon.loop.request(Event.STOP)
    rig.actions[1200] = lambda r: r.daemon.loop.request(Event.ARM)
    for _ in range(1800):
        rig.run(1)
        recorder.record(core)
    segments = recorder.finish()
    assert [s.number for s in segments] == [1, 2]
    first, second = segments
    assert first.last_tick < 1200 < second.first_tick
    whole = recorder.result()
    assert whole is not None
    assert first.metrics.duration_s + second.metrics.duration_s == pytest.approx(whole.duration_s)
    # each segment starts from its own approach: its error is measured from its own start
    assert 0 < first.metrics.joints[0].iae < whole.joints[0].iae
    json = second.to_json(core.changes[0].t_s)
    assert json["segment"] == 2 and json["start_s"] > 1.2 and json["end_s"] > json["start_s"]
