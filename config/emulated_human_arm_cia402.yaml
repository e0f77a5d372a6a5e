# The human-arm parameter set (config/human_arm.yaml) on the built-in emulator with CiA 402
# drives in cyclic synchronous torque (mode 10), as in config/templates/cia402_can0.yaml: what
# that hardware template will do, rehearsed with both arms on both protocols.
extends: emulated_human_arm.yaml
description: >-
  Daemon + in-process emulator: adult upper limb + exoskeleton, two emulated CiA 402 CST
  drives, periodic flexion/extension, approach from the measured pose.
bus:
  channel: exohil-emulated-human-cia402
drives:
  protocol: cia402
  cia402:
    joints:
      - {node_id: 1, preset: emulated-cst-65nm}
      - {node_id: 2, preset: emulated-cst}
    heartbeat_producer_ms: 100
    rpdo_timeout_ms: 20          # drive-side watchdog: no RPDO for 20 ms -> fault, torque off
    master_node_id: 127         # the daemon's heartbeat: COB-ID 0x77F, every 50 ms, from the loop
    master_heartbeat_ms: 50
    heartbeat_consumer_ms: 150  # 0x1016: a silent daemon faults the drives within 150 ms
    temperature_pdo_syncs: 100  # TPDO3: winding temperature (0x2100) every 100th SYNC
daemon:
  velocity_estimate:
    kind: drive   # CiA 402 reports velocity in 32 bits (emulated_human_arm.yaml's filter is MIT's)
safety:
  # The emulated CiA 402 drives report 147456 counts per turn (0.043 mrad): the stuck-encoder
  # check's d can be finer than config/human_arm.yaml's 1 mrad (set for the MIT presets' 0.38 mrad
  # LSB). Its closest approach in normal running here is 0.04 mrad (tools/model_residual.py
  # --check, tools/safety_soak.py): 0.3 mrad keeps a 7x margin and catches a freeze at
  # 0.1 rad/s that the controller pushes at 2.5 rad/s² (b = 5) within ~11 ticks.
  stuck_stop_distance_rad: 0.0003
