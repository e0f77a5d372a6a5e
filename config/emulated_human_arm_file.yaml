# The emulated human arm following a trajectory file (a planned or recorded motion) instead of
# the analytic reference: config/trajectories/reach_to_mouth.csv (docs/daemon.md, "Trajectory
# files"). Before the daemon can arm, the whole curve is checked against the soft position
# limits and velocity limits of safety.joints and reference.file.acceleration_max_rad_s2; the
# approach from the measured pose leads to its first sample.
extends: emulated_human_arm.yaml
description: >-
  Daemon + in-process emulator: adult upper limb + exoskeleton on MIT drives, following the
  planned reach-to-mouth motion of config/trajectories/reach_to_mouth.csv.
reference:
  kind: file
  file:
    path: trajectories/reach_to_mouth.csv
    acceleration_max_rad_s2: [4.0, 8.0]
