# A bring-up rehearsal on the emulator: the held human arm of emulated_human_arm_manual.yaml
# on drives that, like real ones, know nothing of the joints. The shoulder drive's power-on
# zero sits at q1 = -0.9 rad, the elbow drive is mounted mirrored with its zero at q2 = 3 rad
# (it counts against the joint): until `exohil monitor --sign-check --write` and `exohil zero`
# have written the calibration file, `exohil check` and `exohil run` refuse (as
# drives.calibration.required makes them do on the hardware templates; docs/daemon.md, bring-up).
extends: emulated_human_arm_manual.yaml
description: >-
  Bring-up rehearsal: emulated human arm held by a person, MIT drives with their own zeros
  and a mirrored elbow drive; calibration required.
bus: {interface: virtual, channel: exohil-emulated-bringup}
drives:
  mit:
    command_timeout_s: 0.05                   # the emulated drives' watchdog below
  calibration:
    file: emulated_bringup.calibration.yaml   # written by exohil zero / exohil monitor
    required: true
    zero_pose_rad: [-1.5707963, 1.5707963]   # upper arm hanging, forearm level
emulator:
  drive:
    command_timeout_s: 0.05                   # desktop timing, as config/emulated.yaml
  mounting:                                   # the truth the calibration must find
    - {sign: 1, zero_rad: -0.9, gear_ratio: 1.0}
    - {sign: -1, zero_rad: 3.0, gear_ratio: 1.0}
scenario:
  initial_position_rad: [-1.5707963, 1.5707963]  # at the zero pose at power-on
safety:
  # A desktop rehearsal: the timing of config/emulated.yaml (a 50 ms emulated drive watchdog,
  # 40 ms loop stall bound), not the hardware templates' 20 ms / 15 ms, which a desktop
  # without SCHED_FIFO misses now and then.
  overrun_streak_s: 0.05
  max_stall_s: 0.04
