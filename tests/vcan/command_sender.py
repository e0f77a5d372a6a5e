"""A minimal stand-in for the daemon's sending side: MIT torque commands at 100 Hz, forever.

Run as a separate process by the vcan tests, then killed with SIGKILL: it uses the daemon's own
transport and codec, enters motor mode, prints READY once replies come back, and never sends a
safe stop (a killed process cannot).
"""

import sys
import time
from pathlib import Path

from drives.mit import MitSpecial
from exohil.config import load_config
from exohil.protocols import build_codec
from exohil.transport import Transport


def main() -> int:
    """Send torque commands to both drives until killed."""
    config = load_config(Path(sys.argv[1]))
    codec = build_codec(config.drives, Path(sys.argv[2]))
    transport = Transport.open(config.bus, codec.feedback_ids)
    transport.send_batch([codec.encode_special(j, MitSpecial.ENTER_MOTOR_MODE) for j in (0, 1)])
    ready = False
    while True:
        transport.send_batch(codec.encode_torques((20.0, 10.0)).frames)
        replies = transport.drain(transport.clock() + 0.01, expected=2)
        if replies and not ready:
            ready = True
            sys.stdout.write("READY\n")
            sys.stdout.flush()
        time.sleep(0.01)


if __name__ == "__main__":
    sys.exit(main())
