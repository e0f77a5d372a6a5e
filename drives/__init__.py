"""Drive protocol codecs: pure, stdlib only, used by both the daemon and the emulator.

Modules (none is imported here; import what you use):

* :mod:`drives.frame` — :class:`~drives.frame.CanFrame`, independent of python-can.
* :mod:`drives.errors` — the exception tree (``DriveError`` → ``EncodeError``, ``DecodeError``…).
* :mod:`drives.codec` — the common per-tick surface (``DriveCodec``) and its types.
* :mod:`drives.mit` — MIT mini-cheetah / T-Motor AK / CubeMars "MIT mode".
* :mod:`drives.canopen_ids`, :mod:`drives.cia301`, :mod:`drives.cia402`,
  :mod:`drives.cia402_state`, :mod:`drives.cia402_startup` — CANopen CiA 301/402 (CST).
* :mod:`drives.cia402_od` — the object dictionary via python-canopen: the only module that
  imports a third-party package.
"""
