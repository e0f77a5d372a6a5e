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
