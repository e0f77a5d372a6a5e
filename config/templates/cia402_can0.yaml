# TEMPLATE — real CiA 402 drives in cyclic synchronous torque (mode 10) on SocketCAN can0.
# Read every line before strapping anyone in. Bring the bus up first:
#   sudo ip link set can0 up type can bitrate 1000000
# At start-up the daemon configures each drive over SDO (PDO map, mode 10, RPDO watchdog,
# heartbeat), checks mode display = 10 and the rated torque 0x6076 against the preset, then
# starts it with NMT. Then: exohil ctl arm.
extends: ../human_arm.yaml
description: >-
  TEMPLATE: two CiA 402 CST drives on can0 (nodes 1 and 2), human-arm parameters and limits;
  manual arm.
bus:
  interface: socketcan
  channel: can0
  bitrate_bps: 1000000
drives:
  protocol: cia402
  cia402:
    joints:
      # CHECK: add your drive's scaling (rated torque, encoder counts, gear) to
      # config/motors/cia402.yaml and name it here; start-up refuses a rated-torque mismatch.
      - {node_id: 1, preset: emulated-cst-65nm}
      - {node_id: 2, preset: emulated-cst}
    on_out_of_range: raise
    heartbeat_producer_ms: 100
    rpdo_timeout_ms: 20         # drive-side watchdog: no RPDO for 20 ms -> fault, torque off
    master_node_id: 127         # the daemon's heartbeat: COB-ID 0x77F, every 50 ms, from the loop
    master_heartbeat_ms: 50
    heartbeat_consumer_ms: 150  # 0x1016: a silent daemon faults the drives within 150 ms
    temperature_pdo_syncs: 0    # CHECK: 0x2100 is the emulator's; map your drive's own (0: none)
    sdo_timeout_s: 0.5
  # The joint calibration (docs/daemon.md, bring-up): cia402_can0.calibration.yaml beside this
  # file, written by `exohil monitor --sign-check --write` and `exohil zero --joint N` (the
  # zero pose: upper arm hanging, forearm level, q = (-pi/2, pi/2)). Required: check and
  # run refuse until both joints are zeroed and sign-checked on these very drives (a wrong
  # sign is positive feedback).
  calibration:
    file: cia402_can0.calibration.yaml
    required: true
    zero_pose_rad: [-1.5707963, 1.5707963]   # upper arm hanging, forearm level
daemon:
  rate_hz: 1000
  in_process_emulator: false
  auto_arm: false
  approach_s: 2.0               # at least 2 s, longer if 0.5 rad/s or 2 rad/s² need it
  approach_velocity_rad_s: 0.5
  approach_acceleration_rad_s2: 2.0
  rearm_adaptation: reset       # a re-arm starts d̂ again from d_hat_initial (keep: continue)
  stop_ramp_s: 0.3
  fault_damping_s: 0.2          # CST has no drive damping: quick stop, then disable
  control_socket: runs/exohil.sock
  realtime:
    sched_fifo_priority: 80     # needs CAP_SYS_NICE or an rtprio limit (docs/daemon.md)
    lock_memory: true           # needs CAP_IPC_LOCK or a memlock limit
    cpu_affinity: [1]
    require: true               # refuse to run without them (false: WARNING and carry on)
safety:
  # Time checks, in elapsed time (docs/safety.md): no fresh TPDO for 5 ms is stale feedback;
  # late for 3 ms in a row is an overrun; a tick starting more than 15 ms late (the loop did
  # not run) is a loop stall, below the drives' 20 ms RPDO watchdog (rpdo_timeout_ms).
  stale_feedback_s: 0.005
  overrun_streak_s: 0.003
  max_stall_s: 0.015
