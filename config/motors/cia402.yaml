# CiA 402 CST drive scaling presets (drives.cia402.cia402_presets_from_dict).
#
# rated_torque_nm is the motor rated torque 0x6076 in N*m (the object holds mN*m: read it at
# start-up, see drives.cia402_startup.cst_startup_sequence, and prefer the value the drive
# reports); counts_per_rev is 0x6064 counts per motor revolution; gear_ratio is motor
# revolutions per joint revolution; velocity_counts_per_rev is 0x606C units per motor rev/s
# (omit for counts/s, 60 for rpm); max_torque_permille mirrors 0x6072.

emulated-cst:
  source: exohil emulator defaults (drives/data/cia402_cst.eds), not a real drive
  notes: 0x6076 default 1000 mN*m; 12-bit encoder; 50:1 harmonic gear; 0x6072 default 1000
  scaling:
    rated_torque_nm: 1.0
    counts_per_rev: 4096
    gear_ratio: 50.0
    max_torque_permille: 1000

emulated-cst-65nm:
  source: exohil emulator example sized for the paper's arm (up to ~55 N*m at the shoulder), not a real drive
  notes: 1.3 N*m rated motor torque behind a 50:1 gear, 12-bit encoder; 1000 per mille = 65 N*m at the joint
  scaling:
    rated_torque_nm: 1.3
    counts_per_rev: 4096
    gear_ratio: 50.0
    max_torque_permille: 1000
