"""Drive protocol codecs: pure, stdlib only, used by both the daemon and the emulator.

Each codec compiles one plan per drive when it is built (field scales, ids, :mod:`struct`
layouts); encoding and decoding are then straight-line code building plain values.

Modules (none is imported here; import what you use):

* :mod:`drives.frame` — :class:`~drives.frame.CanFrame`, independent of python-can.
* :mod:`drives.errors` — the exception tree (``DriveError`` → ``EncodeError``, ``DecodeError``…).
* :mod:`drives.codec` — the common per-tick surface (``DriveCodec``), its types, the feedback fold.
* :mod:`drives.mit` — MIT mini-cheetah / T-Motor AK / CubeMars "MIT mode".
* CANopen, one concern per module: :mod:`drives.canopen_ids` (COB-IDs), :mod:`drives.cia301`
  (NMT, SYNC, heartbeat, EMCY), :mod:`drives.cia402` (CST PDO map and codec),
  :mod:`drives.cia402_state` (power state machine), :mod:`drives.cia402_startup` (start-up SDO
  sequence), :mod:`drives.cia402_od` (the object dictionary via python-canopen: the only module
  that imports a third-party package).
"""
