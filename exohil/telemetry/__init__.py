"""Telemetry: the live Rerun dashboard, recordings, CAN logs and replay.

The control loop's process never talks to Rerun. Each tick,
:class:`~exohil.telemetry.pipeline.Telemetry` (the loop's ``on_tick`` hook) packs one
fixed-size record into a ring in shared memory (:mod:`~exohil.telemetry.ring`, records defined
in :mod:`~exohil.telemetry.layout`), and the bus tap
(:class:`~exohil.telemetry.canlog.TappedBus`) packs every frame the daemon sends or receives
into another. A separate telemetry process (:mod:`~exohil.telemetry.process`) drains them twice
a second: the records become :class:`~exohil.telemetry.sample.TickSample` and column batches
(:mod:`exohil.telemetry.columns`, plain numpy) sent with ``send_columns``, the frames go to a
python-can logger. When it falls behind, the oldest records are overwritten, never waited for;
what was lost is counted and shown on the dashboard and in the run summary.

Modules that import ``rerun`` (:mod:`~exohil.telemetry.dashboard`,
:mod:`~exohil.telemetry.recording`) are imported only when a recording is opened (in the
telemetry process, or by ``sim``/``paper``/``replay``), so the loop's process and the pure core
never load it; this package's ``__init__`` imports nothing.
"""
