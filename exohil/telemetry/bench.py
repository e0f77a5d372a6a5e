"""What telemetry costs the loop: the daemon in real time, with every signal streaming or off.

:func:`measure` runs ``exohil run``'s daemon against its in-process emulator (by default
``config/emulated.yaml`` on a fresh virtual channel, no control socket) for a given armed
time, with telemetry attached exactly as ``exohil run`` attaches it (recording, CAN log and
tick index, plus any ``--rerun`` sinks), or with none. On the loop thread it times the
telemetry hook of every tick; the loop's own statistics give compute time (which includes the
bus tap) and lateness. ``tools/bench_telemetry.py`` prints both side by side.
"""

import statistics
import tempfile
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from exohil.app import build_daemon
from exohil.config import load_config
from exohil.config_lookup import shipped_config_dir
from exohil.daemon.loop import ControlLoop
from exohil.daemon.realtime import apply_realtime
from exohil.daemon.recorder import MetricsRecorder
from exohil.metrics import StreamingMetrics
from exohil.telemetry.live import TelemetryOptions, attach
from exohil.telemetry.pipeline import TelemetrySummary
from exohil.telemetry.sinks import SinkSpec

EMULATED = shipped_config_dir() / "emulated.yaml"


def percentile(data: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0..1) of ``data`` by rank; 0 for no data."""
    if not data:
        return 0.0
    ordered = sorted(data)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


@dataclass(frozen=True)
class BenchResult:
    """One real-time run.

    Attributes:
        telemetry: Whether telemetry was on.
        ticks: Ticks run.
        hook_us: The telemetry hook's cost per tick on the loop thread, µs (empty when off).
        compute_us: The loop's compute time per tick, µs (the bus tap included).
        lateness_us: The loop's lateness per tick, µs.
        overruns: Late ticks.
        missed_ticks: Skipped periods.
        summary: What telemetry recorded (None when off).
        wall_s: Wall-clock length of the run, s.
    """

    telemetry: bool
    ticks: int
    hook_us: list[float]
    compute_us: list[float]
    lateness_us: list[float]
    overruns: int
    missed_ticks: int
    summary: TelemetrySummary | None
    wall_s: float

    def lines(self) -> list[str]:
        """A few lines for the operator."""
        label = "telemetry ON " if self.telemetry else "telemetry OFF"
        out = [f"{label}: {self.ticks} ticks in {self.wall_s:.1f} s"]
        if self.hook_us:
            out.append(
                f"  on-tick cost (loop thread): median {statistics.median(self.hook_us):.1f} µs, "
                f"p99 {percentile(self.hook_us, 0.99):.1f} µs, "
                f"max {max(self.hook_us):.1f} µs"
            )
        out += [
            f"  loop compute: median {statistics.median(self.compute_us):.0f} µs, "
            f"p99 {percentile(self.compute_us, 0.99):.0f} µs",
            f"  loop lateness: median {statistics.median(self.lateness_us):.0f} µs, "
            f"p99 {percentile(self.lateness_us, 0.99):.0f} µs, "
            f"max {max(self.lateness_us):.0f} µs; {self.overruns} overruns, "
            f"{self.missed_ticks} missed ticks",
        ]
        if self.summary is not None:
            s = self.summary
            out.append(
                f"  telemetry: {s.samples_sent}/{s.samples_offered} samples sent, "
                f"{s.samples_dropped} dropped; {s.frames_logged} frames logged, "
                f"{s.frames_dropped} dropped; workers busy {s.dashboard_busy_s:.2f} s (dashboard) "
                f"+ {s.canlog_busy_s:.2f} s (CAN log)"
            )
        return out


def measure(
    duration_s: float = 30.0,
    telemetry: bool = True,
    config: Path = EMULATED,
    sinks: Sequence[SinkSpec] = (),
    out_dir: Path | None = None,
    switch_interval_s: float | None = TelemetryOptions.switch_interval_s,
) -> BenchResult:
    """Run the daemon in real time for ``duration_s`` armed seconds and time the telemetry.

    Args:
        duration_s: Armed run length, s (the run adds discovery and the stop ramp).
        telemetry: Attach telemetry (recording, CAN log, ``sinks``) or none.
        config: The daemon's config (its bus channel is replaced by a fresh virtual one and
            its control socket is turned off).
        sinks: Extra Rerun sinks (e.g. ``serve``), as ``--rerun`` gives them.
        out_dir: Where the run's files go (default: a temporary folder, deleted).
        switch_interval_s: The interpreter's switch interval while telemetry runs, s
            (:class:`~exohil.telemetry.live.TelemetryOptions`).
    """
    with tempfile.TemporaryDirectory(prefix="exohil-bench-") as tmp:
        folder = out_dir if out_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        override = folder / f"bench-{uuid.uuid4().hex[:8]}.yaml"
        override.write_text(
            yaml.safe_dump(
                {
                    "extends": str(config.resolve()),
                    "bus": {"channel": f"bench-{uuid.uuid4().hex[:8]}"},
                    "daemon": {"control_socket": None},
                }
            ),
            encoding="utf-8",
        )
        cfg = load_config(override)
        daemon = build_daemon(cfg, config.parent, duration_s)
        try:
            options = TelemetryOptions(
                enabled=telemetry, sinks=tuple(sinks), switch_interval_s=switch_interval_s
            )
            live = attach(daemon, folder, options)
        except BaseException:
            daemon.close()
            raise
        apply_realtime(cfg.daemon.realtime)
        recorder = MetricsRecorder(StreamingMetrics(daemon.core.dt_s, cfg.metrics))
        hook_us: list[float] = []
        compute_us: list[float] = []
        lateness_us: list[float] = []
        clock = time.perf_counter

        def on_tick(loop: ControlLoop) -> None:
            recorder.record(loop.core)
            compute_us.append(loop.stats.compute_us.last)
            lateness_us.append(loop.stats.lateness_us.last)
            if live is not None:
                started = clock()
                live.on_tick(loop)
                hook_us.append((clock() - started) * 1e6)

        daemon.loop.on_tick = on_tick
        started = time.monotonic()
        try:
            daemon.loop.run()
        finally:
            daemon.close()
            summary = live.close() if live is not None else None
        stats = daemon.loop.stats
        return BenchResult(
            telemetry,
            stats.ticks,
            hook_us,
            compute_us,
            lateness_us,
            stats.overruns,
            stats.missed_ticks,
            summary,
            time.monotonic() - started,
        )
