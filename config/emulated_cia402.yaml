# The built-in emulator with CiA 402 drives (cyclic synchronous torque, mode 10): the daemon
# configures both drives over SDO at start-up (PDO map, mode 10, RPDO watchdog, heartbeat),
# starts them with NMT, walks the power state machine to OPERATION ENABLED and runs the paper's
# scenario with RPDO1 + SYNC / TPDO1 + TPDO2 every tick.
extends: emulated.yaml
description: >-
  Daemon + in-process emulator on the virtual bus with two emulated CiA 402 CST drives.
bus:
  channel: exohil-emulated-cia402
drives:
  protocol: cia402
  cia402:
    joints:
      - {node_id: 1, preset: emulated-cst-65nm}
      - {node_id: 2, preset: emulated-cst-65nm}
    heartbeat_producer_ms: 100
    rpdo_timeout_ms: 50   # the drives' watchdog, as the emulated MIT drives' in emulated.yaml
daemon:
  velocity_estimate:
    kind: drive   # CiA 402 reports velocity in 32 bits: no estimator needed (emulated.yaml's is MIT's)
