"""Records the armed ticks of a run so the daemon can report the same metrics as ``sim``."""

from dataclasses import dataclass, field

from exohil.daemon.core import DaemonCore
from exohil.modes import Mode
from exohil.sim import SimTrace, trace_from_rows


@dataclass
class TraceRecorder:
    """Appends one row per armed tick (call :meth:`record` after each tick)."""

    rows: list[tuple[float, ...]] = field(default_factory=list)
    d_hat: list[tuple[float, float, float]] = field(default_factory=list)
    controller: str = ""

    def record(self, core: DaemonCore) -> None:
        """Take the core's last tick if it was a controlled (armed) tick."""
        last = core.last
        if (
            last is None
            or last.control is None
            or last.reference is None
            or last.mode is not Mode.ARMED
        ):
            return
        fb, ref, out = last.feedback, last.reference, last.control
        self.controller = core.controller.name
        self.rows.append(
            (
                last.t_s - core.reference_time_s,
                fb[0].position_rad,
                fb[1].position_rad,
                ref.q1_rad,
                ref.q2_rad,
                fb[0].velocity_rad_s,
                fb[1].velocity_rad_s,
                ref.v1_rad_s,
                ref.v2_rad_s,
                *last.decision.torque_nm,
                *out.surface,
                *out.equivalent_nm,
                *out.switching_nm,
            )
        )
        if out.d_hat is not None:
            self.d_hat.append(out.d_hat)

    def trace(self, dt_s: float) -> SimTrace | None:
        """The recorded run as a :class:`SimTrace` (None if nothing was armed)."""
        if not self.rows:
            return None
        return trace_from_rows(self.controller, dt_s, self.rows, self.d_hat)
