"""The CAN plant emulator: emulated drives around the true arm, on a python-can bus.

The drives speak the daemon's own codecs (:mod:`drives`) and move the *true* plant
(:mod:`exohil.plant`), with encoder, noise, torque-loop and watchdog realism and injectable
faults; lockstep on the virtual bus or real time in ``exohil emulate``. It imports only
``drives`` and exohil's pure arm model, plant, signals, errors and config helpers; the
composition root (``exohil.cli``, ``exohil.app``) opens its bus and hands in its collaborators.
"""
