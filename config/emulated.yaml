# The built-in default of `exohil run`: the daemon and the plant emulator in one process on
# python-can's virtual bus, so it runs anywhere with no hardware. The scenario is the paper's
# (section 5, ANTSMC with the calibrated gains: docs/paper.md) on two emulated MIT drives.
extends: vcan.yaml
description: >-
  Daemon + in-process emulator on the virtual bus: the paper's scenario (calibrated ANTSMC)
  on two emulated MIT drives (AK10-9 ranges), 1 kHz, safety supervisor on.
bus:
  interface: virtual
  channel: exohil-emulated
drives:
  mit:
    command_timeout_s: 0.05  # the emulated drives' watchdog below, declared to the daemon
emulator:
  physics_rate_hz: 1000  # one physics step per tick: the emulator shares the loop's 1 ms
  drive:
    # The emulated drives' watchdog: zero torque 50 ms after the last command. This demo runs
    # on a desktop without SCHED_FIFO, with the dashboard's Rerun sends still in the loop's
    # process (docs/telemetry.md), which stall the loop for 15-30 ms now and then; the
    # hardware templates and the emulated human arm keep the drives' 20 ms.
    command_timeout_s: 0.05
daemon:
  rate_hz: 1000
  in_process_emulator: true
  control_socket: runs/exohil.sock
safety:
  # The in-process emulator advances inside this loop's 1 ms, so on a busy shared machine the
  # loop runs late more often than it would against real drives. The hardware templates keep
  # the default 3 ms; late for 50 ms in a row is still a fault here (the streak counts from
  # the first late tick's deadline, a stall included: at least max_stall_s below).
  overrun_streak_s: 0.05
  # Time checks (elapsed time on the tick clock): stale feedback after 5 ms without a fresh
  # reply; a tick starting more than 40 ms late (the loop did not run: a stall) is a fault,
  # below the emulated drives' 50 ms watchdog (emulator.drive.command_timeout_s above; the
  # hardware templates: 15 ms against 20 ms).
  stale_feedback_s: 0.005
  max_stall_s: 0.04
controllers:
  antsmc:
    # Gains `exohil ctl set KEY VALUE` may change while the daemon runs (applied at the next
    # tick, refused outside these ranges; docs/daemon.md). The configured values lie inside.
    live:
      - {key: beta, low: 0.2, high: 2.0}       # surface gain β (eq. 15)
      - {key: sigma, low: 0.1, high: 200.0}    # adaptation rates σ (eq. 28)
      - {key: alpha2, low: 0.1, high: 1.0}     # switching gain factor α2 (eq. 23)
      - {key: delta, low: 0.005, high: 0.1}    # boundary-layer width δ (eq. 27/30), rad
