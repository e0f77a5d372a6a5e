"""Echo peer for the vcan tests: a separate process on the same SocketCAN interface.

Stands in for a drive. It speaks raw SocketCAN through the standard library only (``AF_CAN``
socket, ``struct can_frame``, ``CAN_RAW_FILTER``), neither exohil nor python-can, so the
daemon-side transport is checked against an independent implementation; and it starts fast
under emulation (the tests run it with ``python -S``). Identifiers are written as candump writes
them: 3 hex digits for an 11-bit id, 8 for a 29-bit id (``181`` versus ``00000181``).

For every frame on the request id it answers, in this order:

* one frame per ``--noise`` id, carrying the request's payload unchanged (traffic the daemon
  must never see when its kernel filters are installed);
* one frame on the reply id whose payload is the request's reversed, each byte XOR 0xFF.

Protocol on stdout: ``READY`` once its socket is bound and filtered (the caller may start
sending), then ``DONE <n>`` after answering ``--count`` requests; exit status 0. If
``--timeout-s`` passes first it writes the shortfall on stderr and exits with status 2.

Usage: ``python -S echo_peer.py --channel vcan0 --request 101 --reply 181 --count 300``
"""

import argparse
import socket
import struct
import sys
import time

EXIT_TIMEOUT = 2
CAN_FRAME = struct.Struct("=IB3x8s")
"""``struct can_frame``: can_id (with the EFF/RTR/ERR flags), length, 3 pad bytes, data[8]."""


def parse_id(text: str) -> int:
    """candump notation to a kernel can_id: ``181`` is 0x181, ``00000181`` 0x181 | EFF."""
    if len(text) not in (3, 8):
        raise argparse.ArgumentTypeError(f"{text!r}: want 3 (11-bit) or 8 (29-bit) hex digits")
    value = int(text, 16)
    if len(text) == 3:
        if value > socket.CAN_SFF_MASK:
            raise argparse.ArgumentTypeError(f"{text!r}: not an 11-bit id")
        return value
    if value > socket.CAN_EFF_MASK:
        raise argparse.ArgumentTypeError(f"{text!r}: not a 29-bit id")
    return value | socket.CAN_EFF_FLAG


def reply_payload(data: bytes) -> bytes:
    """The reply's payload: the request's bytes reversed, each XOR 0xFF."""
    return bytes(b ^ 0xFF for b in reversed(data))


def pack(can_id: int, data: bytes) -> bytes:
    """One classic data frame."""
    return CAN_FRAME.pack(can_id, len(data), data.ljust(8, b"\0"))


def main(argv: list[str] | None = None) -> int:
    """Answer ``--count`` requests, then exit (see the module docstring)."""
    parser = argparse.ArgumentParser(description="SocketCAN echo peer of the vcan tests")
    parser.add_argument("--channel", default="vcan0")
    parser.add_argument("--request", type=parse_id, required=True)
    parser.add_argument("--reply", type=parse_id, required=True)
    parser.add_argument("--noise", type=parse_id, action="append", default=[])
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--timeout-s", type=float, default=300.0)
    args = parser.parse_args(argv)
    request: int = args.request
    noise: list[int] = args.noise

    with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as sock:
        # Exact match on id and format (11-bit vs 29-bit); RTR frames never match.
        mask = socket.CAN_EFF_FLAG | socket.CAN_RTR_FLAG
        mask |= socket.CAN_EFF_MASK if request & socket.CAN_EFF_FLAG else socket.CAN_SFF_MASK
        sock.setsockopt(
            socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, struct.pack("=II", request, mask)
        )
        sock.bind((args.channel,))
        sys.stdout.write("READY\n")
        sys.stdout.flush()
        deadline = time.monotonic() + args.timeout_s
        answered = 0
        while answered < args.count:
            remaining = deadline - time.monotonic()
            try:
                if remaining <= 0:
                    raise TimeoutError
                sock.settimeout(remaining)
                raw = sock.recv(CAN_FRAME.size)
            except TimeoutError:
                sys.stderr.write(
                    f"echo_peer: timeout after {args.timeout_s} s: "
                    f"answered {answered} of {args.count} requests\n"
                )
                return EXIT_TIMEOUT
            can_id, length, padded = CAN_FRAME.unpack(raw)
            if can_id != request:  # the kernel filter already matched; defensive
                continue
            data = padded[:length]
            for noise_id in noise:
                sock.send(pack(noise_id, data))
            sock.send(pack(args.reply, reply_payload(data)))
            answered += 1
    sys.stdout.write(f"DONE {answered}\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
