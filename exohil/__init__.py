"""exohil: hardware-in-the-loop control of a two-joint upper-limb exoskeleton."""

__version__ = "0.1.0"
