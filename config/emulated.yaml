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
daemon:
  rate_hz: 1000
  in_process_emulator: true
  auto_arm: true
  approach_s: 0.0        # the paper's scenario starts 0.6 / 0.55 rad off the reference on purpose
  control_socket: runs/exohil.sock
safety:
  # The paper's arm is not a human arm (J = 5 kg·m², L1 = 1 m): limits sized for its scenario.
  joints:
    - {position_hard_rad: [-0.5, 2.5], position_soft_rad: [-0.3, 2.3], velocity_max_rad_s: 4.0,
       torque_max_nm: 60.0, torque_slew_nm_per_s: 20000.0}
    - {position_hard_rad: [-0.5, 2.5], position_soft_rad: [-0.3, 2.3], velocity_max_rad_s: 4.0,
       torque_max_nm: 60.0, torque_slew_nm_per_s: 20000.0}
