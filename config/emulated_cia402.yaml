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
    master_node_id: 127         # the daemon's heartbeat: COB-ID 0x77F, every 50 ms, from the loop
    master_heartbeat_ms: 50
    heartbeat_consumer_ms: 150  # 0x1016: a silent daemon faults the drives within 150 ms
    temperature_pdo_syncs: 100  # TPDO3: winding temperature (0x2100) every 100th SYNC
daemon:
  velocity_estimate:
    kind: drive   # CiA 402 reports velocity in 32 bits: no estimator needed (emulated.yaml's is MIT's)
