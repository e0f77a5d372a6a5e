"""Telemetry: the live Rerun dashboard, recordings, CAN logs and replay.

The control loop never talks to Rerun. Each tick, :class:`~exohil.telemetry.pipeline.Telemetry`
(the loop's ``on_tick`` hook) offers a :class:`~exohil.telemetry.sample.TickSample` — references
and floats, a few µs — to a bounded buffer, and the bus tap
(:class:`~exohil.telemetry.canlog.TappedBus`) offers every frame the daemon sends or receives to
another. A worker thread drains both a few tens of times per second: the samples become columns
(:mod:`exohil.telemetry.columns`, plain numpy) sent with ``send_columns``, the frames go to a
python-can logger. When a sink stalls the buffers fill, further samples are dropped and counted,
and the count is shown on the dashboard and in the run summary.

Modules that import ``rerun`` (:mod:`~exohil.telemetry.dashboard`,
:mod:`~exohil.telemetry.recording`) are imported only when a recording is opened, so
``exohil sim`` without ``--rerun`` and the pure core never load it; this package's ``__init__``
imports nothing.
"""
