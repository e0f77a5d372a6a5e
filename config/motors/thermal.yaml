# Winding thermal constants per motor (drives.motor_thermal.thermal_presets_from_dict), for the
# emulated drives' winding-temperature model and the check of safety.thermal.limit_c.
#
# Names are those of mit.yaml (models) and cia402.yaml (presets); a motor without an entry has
# no thermal model in the emulator (it reports a constant ambient temperature).
# Model (drives/motor_thermal.py): P = R * (tau / k_t)^2; C dT/dt = P - (T - T_ambient) / R_th
# with C = tau_th / R_th: a constant torque heats the winding towards T_ambient + R_th * P.
#
# ASSUMPTIONS, not datasheet values: the vendors publish neither a winding-to-ambient thermal
# resistance nor a time constant for these actuators, and the copper-loss resistance and
# torque constant below are estimates (k_t from the KV rating: 9.55 / KV N*m/A at the motor,
# times the gear ratio; R from the class of motor). They are chosen so that the rated
# continuous torque settles 40-70 K above ambient in minutes. Identify them on the real
# actuator (a constant-current heat run, temperature logged from `exohil ctl status`) before
# relying on the emulator's temperatures; the daemon itself only reads the temperature the
# drive reports.

AK10-9-v1.1:
  source: assumption (KV 100, 9:1 gear; rated 18 N*m settles ~65 K above ambient)
  thermal:
    loss_resistance_ohm: 0.15
    torque_constant_nm_per_a: 0.86
    thermal_resistance_k_per_w: 1.0
    thermal_time_constant_s: 300.0
    max_winding_c: 100.0

AK80-9:
  source: assumption (KV 100, 9:1 gear; rated 9 N*m settles ~45 K above ambient)
  thermal:
    loss_resistance_ohm: 0.25
    torque_constant_nm_per_a: 0.86
    thermal_resistance_k_per_w: 1.6
    thermal_time_constant_s: 240.0
    max_winding_c: 100.0

emulated-cst:
  source: assumption for the emulator's example drive (50 N*m at the joint settles ~60 K up)
  thermal:
    loss_resistance_ohm: 0.5
    torque_constant_nm_per_a: 5.0
    thermal_resistance_k_per_w: 1.2
    thermal_time_constant_s: 300.0
    max_winding_c: 110.0

emulated-cst-65nm:
  source: assumption for the emulator's example drive (65 N*m at the joint settles ~68 K up)
  thermal:
    loss_resistance_ohm: 0.4
    torque_constant_nm_per_a: 5.0
    thermal_resistance_k_per_w: 1.0
    thermal_time_constant_s: 300.0
    max_winding_c: 110.0
