"""CAN plant emulator: emulated drives around the arm model (placeholder until its issue)."""
