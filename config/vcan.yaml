# The paper's arm on a real SocketCAN bus: `exohil emulate --config config/vcan.yaml` in one
# process, the daemon in another. Bring vcan0 up first:
#   sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0
extends: paper_calibrated.yaml
description: >-
  Paper scenario (ANTSMC, beta 0.5, sigma 100) against the plant emulator on vcan0: two MIT-protocol
  drives (AK10-9 ranges: the paper's arm needs up to ~55 N·m at the shoulder).
bus:
  interface: socketcan
  channel: vcan0
drives:
  protocol: mit
  mit:
    joints:
      - {driver_id: 1, model: AK10-9-v1.1}
      - {driver_id: 2, model: AK10-9-v1.1}
    reply_id: 0
    # The drives' own watchdog: the emulator's command_timeout_s below (`exohil emulate` reads
    # this file). MIT cannot set it on the bus, so a config that drives motors declares it.
    command_timeout_s: 0.02
emulator:
  physics_rate_hz: 2000
  seed: 1
  drive:
    encoder_counts_per_rev: 147456   # 14-bit encoder behind a 9:1 gearbox
    velocity_filter_hz: 300
    torque_limit_nm: 65
    current_loop_time_constant_s: 0.0003
    command_timeout_s: 0.02          # drive-side watchdog: zero torque 20 ms after the last command
    # `exohil emulate` runs on its own, before and between daemon runs: without brakes the undriven
    # arm would swing under gravity all that time (and be far outside the limits when a daemon
    # starts). Brakes hold it while the drives are not in motor mode, as on most exoskeletons.
    holding_brake: true
daemon:
  rate_hz: 1000
  in_process_emulator: false   # the emulator runs as its own process: exohil emulate
  auto_arm: true               # an emulator on the other end: arm as soon as healthy
  # Every arm and re-arm approaches the reference's start from the measured pose (no q_d jump):
  # 0 = the shortest minimum-jerk move within the speed and acceleration below (2.25 s from the
  # paper's q(0) = (0.8, 0.9) to q_d(0) = (0.2, 0.35)). The paper's initial error is therefore
  # not part of the daemon's scenario; `exohil sim` keeps it.
  approach_s: 0.0
  approach_velocity_rad_s: 0.5        # peak approach speed, any joint
  approach_acceleration_rad_s2: 2.0   # peak approach acceleration, any joint
  rearm_adaptation: reset             # re-arm: d̂ back to d_hat_initial (keep: continue)
  control_socket: runs/exohil-vcan.sock
  # MIT replies carry velocity in 12 bits (24.4 mrad/s steps) and position in 16 (0.38 mrad):
  # fed straight into |e2|^0.6 (eq. 21) and S (eq. 15) the steps make the torque chatter
  # (10 s lockstep, config/emulated.yaml: total variation 169 / 125 N·m/s against 17.5 / 15.5
  # on CiA 402). A Kalman filter on (q, q̇, model error) with the nominal model's acceleration
  # brings it to 26 / 21 N·m/s with IAE 18 % / 10 % lower (docs/daemon.md, "Velocity
  # estimation"; the lag: 1.9 ms at 0.5 Hz, 20 ms at 2 Hz for motion the model misses).
  velocity_estimate:
    kind: kalman
    position_noise_rad: 1.1e-4         # 0.38 mrad / √12
    velocity_noise_rad_s: 7.0e-3       # 24.4 mrad/s / √12
    acceleration_noise_rad_s2: 0.05    # the nominal model's acceleration error
    bias_rate_rad_s3: 0.05             # how fast that error drifts
    filter_position: true
safety:
  # Stuck encoder (docs/safety.md): a reading frozen while the nominal model, ± b per joint,
  # says the joint must have moved more than 2 mrad. b from 60 s lockstep of every controller
  # (tools/model_residual.py): |q̈_true − q̈_model| peaks at 0.45 rad/s² armed (MIT and CiA 402),
  # 1.28 in the CiA 402 enable walk (braked for a tick): b = 2 rad/s² per joint.
  model_acceleration_error_rad_s2: [2.0, 2.0]
  # Tracking lost: |q_d − q| above 0.15 rad for more than 0.5 s while armed. Normal running on
  # this arm (10 s lockstep, every tracking controller, approach included) peaks at 0.030 rad
  # (ANTSMC calibrated), 0.043 (RNTSMC), 0.017 (Mobayen), 0.013 (CTC-PD), never above 0.05 rad:
  # 3.5x margin. The printed ANTSMC gains (config/paper.yaml) exceed it for over 1 s.
  tracking_error_rad: 0.15
  tracking_error_s: 0.5
  # Feedback plausibility (docs/safety.md): the position must move as the reported velocity
  # integrates, within 0.01 rad beyond 0.02 rad/s·T (half the AK presets' 24.4 mrad/s velocity
  # LSB: a still MIT joint reads +12.2 mrad/s); 10 s lockstep on this arm: |Δq − ∫v dt| peaks at 0.4 mrad.
  # While armed the reported torque must follow the command within 2 N·m (20 ms at most
  # outside: a drive out of motor mode reports ~0 N·m). After a stuck, jumping or implausible
  # encoder, or a drive not applying torque, a reset needs 0.5 s of plausible feedback.
  feedback_mismatch_rad: 0.01
  feedback_velocity_tolerance_rad_s: 0.02
  torque_mismatch_nm: 2.0
  torque_mismatch_s: 0.02
  feedback_healthy_s: 0.5
  # The paper's arm is not a human arm (J = 5 kg·m², L1 = 1 m): limits sized for its scenario.
  joints:
    - {position_hard_rad: [-0.5, 2.5], position_soft_rad: [-0.3, 2.3], velocity_max_rad_s: 4.0,
       torque_max_nm: 60.0, torque_slew_nm_per_s: 20000.0}
    - {position_hard_rad: [-0.5, 2.5], position_soft_rad: [-0.3, 2.3], velocity_max_rad_s: 4.0,
       torque_max_nm: 60.0, torque_slew_nm_per_s: 20000.0}
controllers:
  # The daemon's ANTSMC on the emulated paper arm keeps the gains every measured safety margin
  # and the velocity-estimation numbers of docs/daemon.md were taken with (the previous
  # calibration: β 0.5, σ 100, d̂(0) = the printed bounds); paper_calibrated.yaml's fair
  # comparison reads β as 0.75 for all three controllers (docs/paper.md).
  antsmc:
    beta: [0.5, 0.5]
    sigma: [100.0, 100.0, 100.0]
    d_hat_initial: [2.0, 5.0, 9.0]
