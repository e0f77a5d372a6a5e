# TEMPLATE — real MIT-protocol drives (T-Motor AK / CubeMars in MIT mode) on SocketCAN can0.
# Read every line before strapping anyone in. Bring the bus up first:
#   sudo ip link set can0 up type can bitrate 1000000
# Then: exohil run --config config/templates/mit_can0.yaml   (arms only on `exohil ctl arm`)
extends: ../human_arm.yaml
description: >-
  TEMPLATE: two MIT drives on can0 (AK10-9 shoulder id 1, AK80-9 elbow id 2), human-arm
  parameters and limits; manual arm.
bus:
  interface: socketcan
  channel: can0
  bitrate_bps: 1000000          # set on the interface with `ip link` for socketcan
drives:
  protocol: mit
  mit:
    joints:
      - {driver_id: 1, model: AK10-9-v1.1}   # CHECK: your drive's CAN id and firmware preset
      - {driver_id: 2, model: AK80-9}        # config/motors/mit.yaml lists the presets
    reply_id: 0                              # the "master" id your firmware replies to
    on_out_of_range: raise                   # on hardware, refuse rather than clamp
    # MIT has no protocol message for the drive-side command timeout: set it to <= 20 ms with
    # the vendor's tool (CubeMars "CAN timeout"), test it with `exohil ctl` + kill -9 before
    # use, and declare it here. CHECK: `exohil check` refuses more than 100 ms, or none.
    command_timeout_s: 0.02
  # The joint calibration (docs/daemon.md, bring-up): mit_can0.calibration.yaml beside this
  # file, written by `exohil monitor --sign-check --write` and `exohil zero --joint N` (the
  # zero pose: upper arm hanging, forearm level, q = (-pi/2, pi/2)). Required: check and
  # run refuse until both joints are zeroed and sign-checked on these very drives (a wrong
  # sign is positive feedback).
  calibration:
    file: mit_can0.calibration.yaml
    required: true
    zero_pose_rad: [-1.5707963, 1.5707963]   # upper arm hanging, forearm level
daemon:
  rate_hz: 1000
  in_process_emulator: false
  auto_arm: false               # arm explicitly: exohil ctl arm
  approach_s: 2.0               # the reference starts from where the arm is, at least 2 s
  approach_velocity_rad_s: 0.5  # and longer if needed to stay within 0.5 rad/s, 2 rad/s²
  approach_acceleration_rad_s2: 2.0
  rearm_adaptation: reset       # a re-arm starts d̂ again from d_hat_initial (keep: continue)
  stop_ramp_s: 0.3
  fault_damping_s: 0.5
  control_socket: runs/exohil.sock
  # MIT's 12-bit velocity makes the sliding-mode torque chatter (docs/daemon.md, "Velocity
  # estimation"). The Kalman filter of config/vcan.yaml removes it, but on the human arm it
  # slows the stuck-encoder check (config/emulated_human_arm.yaml, docs/safety.md): this
  # template feeds the drive's reading to the controller as it is. To try the filter on the
  # rig: kind: kalman with the noise values of config/vcan.yaml, the model error
  # (tools/model_residual.py) as acceleration_noise_rad_s2, and the fault campaign rerun.
  velocity_estimate:
    kind: drive
  realtime:
    sched_fifo_priority: 80     # needs CAP_SYS_NICE or an rtprio limit (docs/daemon.md)
    lock_memory: true           # needs CAP_IPC_LOCK or a memlock limit
    cpu_affinity: [1]
    require: true               # refuse to run without them (false: WARNING and carry on)
safety:
  fault_damping_nm_s_per_rad: 1.0   # MIT Kd during safe stop
  # Time checks, in elapsed time (docs/safety.md): no fresh reply for 5 ms is stale feedback;
  # late for 3 ms in a row is an overrun; a tick starting more than 15 ms late (the loop did
  # not run) is a loop stall, below the drives' 20 ms watchdog (drives.mit.command_timeout_s).
  stale_feedback_s: 0.005
  overrun_streak_s: 0.003
  max_stall_s: 0.015
