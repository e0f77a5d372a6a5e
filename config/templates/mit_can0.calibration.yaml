# Joint calibration, written by `exohil init (starter: nothing zeroed or checked)` at 2026-12-16T21:31:30Z.
# q = offset_rad + sign * drive_position / gear_ratio (exohil/calibration.py).
# `exohil zero` sets offset_rad, `exohil monitor --sign-check --write` sets sign;
# gear_ratio is the transmission between the drive and the joint (edit by hand).
calibration:
  written_utc: '2026-12-16T21:31:30Z'
  written_by: 'exohil init (starter: nothing zeroed or checked)'
  joints:
  - drive:
      protocol: mit
      drive_id: 1
      model: AK10-9-v1.1
      serial: null
    sign: 1
    offset_rad: 0.0
    gear_ratio: 1.0
    zeroed_utc: null
    sign_checked_utc: null
  - drive:
      protocol: mit
      drive_id: 2
      model: AK80-9
      serial: null
    sign: 1
    offset_rad: 0.0
    gear_ratio: 1.0
    zeroed_utc: null
    sign_checked_utc: null
