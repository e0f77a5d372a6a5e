# MIT-mode field ranges per motor model and firmware (T-Motor / CubeMars AK series).
#
# Ranges are firmware dependent and not discoverable on the bus
# (dfki-ric-underactuated-lab/mini-cheetah-tmotor-python-can#4, #7): check the firmware version
# printed by the drive and the vendor manual before using a preset on hardware.
# Loaded with yaml.safe_load and drives.mit.mit_presets_from_dict; every range is [min, max].
# `torque_nm` sets command and reply torque ranges alike; give `command_torque_nm` and
# `reply_torque_nm` instead where the firmware's reply range differs (Katz firmware adds a
# current-sense buffer to the reply range).
# reply_bytes: 8 = temperature (byte 6, whole degC, no offset — unverified) and error code
# (byte 7); TMotorCANControl reads both. The dfki sources decode bytes 0-5 only, so their
# firmware's DLC is unverified: a mismatch is reported as DecodeError(field="length").
# Sources: each preset's `source` (the open-source drivers that publish the ranges).

AK80-9:
  source: neurobionics/TMotorCANControl src/TMotorCANControl/mit_can.py
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-50.0, 50.0]
    torque_nm: [-18.0, 18.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK80-9-v1.1:
  source: dfki-ric-underactuated-lab/mini-cheetah-tmotor-python-can canmotorlib.py
  notes: firmware V1.1; reply DLC unverified
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-22.5, 22.5]
    torque_nm: [-18.0, 18.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK80-9-v2.0:
  source: dfki-ric-underactuated-lab/mini-cheetah-tmotor-python-can canmotorlib.py
  notes: firmware V2.0; reply DLC unverified
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-25.64, 25.64]
    torque_nm: [-18.0, 18.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK80-6-v1.0:
  source: dfki-ric-underactuated-lab/mini-cheetah-tmotor-python-can canmotorlib.py
  notes: firmware V1.0; reply DLC unverified
  reply_bytes: 8
  ranges:
    position_rad: [-95.5, 95.5]
    velocity_rad_s: [-45.0, 45.0]
    torque_nm: [-18.0, 18.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK80-6-v1.1:
  source: dfki-ric-underactuated-lab/mini-cheetah-tmotor-python-can canmotorlib.py
  notes: firmware V1.1; reply DLC unverified
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-22.5, 22.5]
    torque_nm: [-12.0, 12.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK80-6-v2.0:
  source: dfki-ric-underactuated-lab/mini-cheetah-tmotor-python-can canmotorlib.py
  notes: >-
    firmware V2.0; reply DLC unverified; issue #7 reports V_max of about 21.5 rad/s working
    for one "V2.0" unit instead of 76
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-76.0, 76.0]
    torque_nm: [-12.0, 12.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK10-9-v1.1:
  source: TMotorCANControl mit_can.py and dfki canmotorlib.py (agree)
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-50.0, 50.0]
    torque_nm: [-65.0, 65.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK60-6:
  source: neurobionics/TMotorCANControl src/TMotorCANControl/mit_can.py
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-50.0, 50.0]
    torque_nm: [-15.0, 15.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK70-10:
  source: neurobionics/TMotorCANControl src/TMotorCANControl/mit_can.py
  notes: dfki canmotorlib.py gives +-24 N*m instead of +-25
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-50.0, 50.0]
    torque_nm: [-25.0, 25.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]

AK80-64:
  source: neurobionics/TMotorCANControl src/TMotorCANControl/mit_can.py
  reply_bytes: 8
  ranges:
    position_rad: [-12.5, 12.5]
    velocity_rad_s: [-8.0, 8.0]
    torque_nm: [-144.0, 144.0]
    kp_nm_per_rad: [0.0, 500.0]
    kd_nm_s_per_rad: [0.0, 5.0]
