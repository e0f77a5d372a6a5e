"""The loop's timing as the supervisor sees it, in elapsed time: overrun streaks and stalls.

Pure; the real-time loop (``exohil.daemon.loop``) and the replay of a CAN log
(``exohil.telemetry.replay``) both compute the tick's timing inputs here, so a replay gives the
core what the run gave it.

* **Overrun time**: a late tick (started more than ``late_fraction`` of a period after its
  deadline, or after skipping periods) continues the streak; the overrun time is from the
  deadline of the streak's first late tick (the one the loop took, after skipping) to the end
  of the current tick's period: n consecutive late ticks at period T are n·T, periods skipped
  after the first count as the time they took. An on-time tick ends the streak.
* **Stall**: how late a tick started after the deadline it should have kept, the periods it
  skipped included: the time the loop did not run.
"""


def overrun(
    since_s: float | None, deadline_s: float, period_s: float, late: bool
) -> tuple[float | None, float]:
    """The streak's new start and the overrun time after a tick.

    Args:
        since_s: Deadline of the current streak's first late tick (None: no streak), s.
        deadline_s: This tick's deadline (after skipping missed periods), s.
        period_s: The control period, s.
        late: This tick started late.

    Returns:
        The next ``since_s`` and the overrun time, s (0 on time).
    """
    if not late:
        return None, 0.0
    start = deadline_s if since_s is None else since_s
    return start, deadline_s + period_s - start
