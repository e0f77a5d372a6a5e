# The realistic human-arm parameter set (config/human_arm.yaml) on the built-in emulator, with
# the drives of config/templates/mit_can0.yaml: what the hardware template will do, rehearsed.
extends: human_arm.yaml
description: >-
  Daemon + in-process emulator: adult upper limb + exoskeleton, MIT drives (AK10-9 shoulder,
  AK80-9 elbow), periodic flexion/extension, approach from the measured pose.
bus: {interface: virtual, channel: exohil-emulated-human}
drives:
  protocol: mit
  mit:
    joints:
      - {driver_id: 1, model: AK10-9-v1.1}
      - {driver_id: 2, model: AK80-9}
    reply_id: 0
emulator:
  physics_rate_hz: 1000
  seed: 1
  drive:
    encoder_counts_per_rev: 147456
    velocity_filter_hz: 300
    torque_limit_nm: 18
    current_loop_time_constant_s: 0.0003
    command_timeout_s: 0.02
daemon:
  rate_hz: 1000
  in_process_emulator: true
  auto_arm: true
  approach_s: 1.0                     # at least 1 s, longer if the limits below need it
  approach_velocity_rad_s: 0.5
  approach_acceleration_rad_s2: 2.0
  rearm_adaptation: reset             # re-arm: d̂ back to d_hat_initial (keep: continue)
  control_socket: runs/exohil.sock
  # MIT's 12-bit velocity makes the sliding-mode torque chatter, and the Kalman filter of
  # config/vcan.yaml removes it here too (10 s lockstep: torque total variation 48.9 / 49.8 →
  # 4.5 / 3.1 N·m/s; docs/daemon.md, "Velocity estimation"). But on this light arm the filter
  # slows the stuck-encoder check: a frozen reading is followed by the filter's model
  # prediction, the controller pushes less against it, and the fault campaign's stuck
  # encoder took up to 74-134 ticks instead of 11-25 (docs/safety.md). Until the two are
  # reconciled the human arm feeds the drive's velocity to the controller: safety first.
  velocity_estimate:
    kind: drive
safety:
  overrun_streak_s: 0.02   # as in config/emulated.yaml: the emulator shares the loop's 1 ms
  stale_feedback_s: 0.005
  max_stall_s: 0.015       # below the emulated drives' 20 ms watchdog
