# The emulated human arm (config/emulated_human_arm.yaml) for rehearsing the manual workflow of
# the hardware templates: `auto_arm: false`, and a person holding the arm (emulator.support):
# the undriven arm stays where it is held instead of falling, so there is time to start,
# `exohil ctl status`, `exohil ctl arm`, run, `exohil ctl stop`. The person lets a joint go
# once its drive takes the load and catches it again when the drive lets go.
extends: emulated_human_arm.yaml
description: >-
  Daemon + in-process emulator: the emulated human arm held by a person (passive support),
  MIT drives, manual arm (exohil ctl arm).
bus: {interface: virtual, channel: exohil-emulated-human-manual}
emulator:
  support:
    enabled: true
    gravity_fraction: 1.0               # the person carries the arm's weight
    stiffness_nm_per_rad: [20.0, 8.0]   # and holds it where it is
    damping_nm_s_per_rad: [4.0, 1.5]
    torque_limit_nm: [30.0, 15.0]       # a hand's strength
    release_torque_nm: 0.5              # lets go once the drive takes over
    release_s: 0.1
daemon:
  auto_arm: false
safety:
  # A person's hands on the arm are a torque the nominal model does not know (up to the
  # torque_limit_nm above while they hold it, as the drive takes over at arming): the stuck
  # check's structured allowance (model_torque_error_nm: friction and disturbance only) does not
  # hold, so this config keeps the constant allowance model_acceleration_error_rad_s2 alone.
  model_mass_error: 0.0
  model_torque_error_nm: [0.0, 0.0]
  model_acceleration_margin_rad_s2: [0.0, 0.0]
