"""Where a recording goes: the ``--rerun SINK`` grammar of the command line (no I/O here).

=========================  ===========================================================
``spawn``                  spawn a native viewer (``127.0.0.1:9876``) and stream to it
``spawn=PORT``             the same on another port
``connect``                stream to a running viewer (``rerun+http://127.0.0.1:9876/proxy``)
``connect=URL``            stream to the viewer at ``URL`` (``rerun+http://HOST:PORT/proxy``)
``serve``                  host a gRPC server and the web viewer, both bound to 127.0.0.1
                           (gRPC 9876, web 9090)
``serve=GRPC[:WEB]``       the same on other ports
``PATH.rrd`` / ``save=PATH``  save to an ``.rrd`` file
=========================  ===========================================================

Several sinks may be given at once (the option repeats).
"""

import argparse
import enum
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote, urlparse

from exohil.errors import ExohilError

DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
LOOPBACK = "127.0.0.1"


class TelemetryError(ExohilError):
    """A telemetry sink could not be opened or a log could not be read."""


class SinkKind(enum.Enum):
    """The kinds of Rerun sink."""

    SPAWN = "spawn"
    CONNECT = "connect"
    SERVE = "serve"
    SAVE = "save"


@dataclass(frozen=True, slots=True)
class SinkSpec:
    """One Rerun sink.

    Attributes:
        kind: What to do with the recording.
        url: gRPC URL to connect to (CONNECT), else empty.
        path: File to save to (SAVE), else None.
        grpc_port: Port of the spawned viewer (SPAWN) or of the served gRPC server (SERVE).
        web_port: Port of the served web viewer (SERVE).
    """

    kind: SinkKind
    url: str = ""
    path: Path | None = None
    grpc_port: int = DEFAULT_GRPC_PORT
    web_port: int = DEFAULT_WEB_PORT

    def describe(self) -> str:
        """One line for the operator: where the data goes."""
        if self.kind is SinkKind.SAVE:
            return f"saving to {self.path}"
        if self.kind is SinkKind.CONNECT:
            return f"streaming to the viewer at {self.url}"
        if self.kind is SinkKind.SPAWN:
            return f"streaming to a spawned native viewer on {LOOPBACK}:{self.grpc_port}"
        return f"serving on {web_viewer_url(self.grpc_port, self.web_port)}"


def grpc_url(port: int, host: str = LOOPBACK) -> str:
    """The gRPC proxy URL of a Rerun server."""
    return f"rerun+http://{host}:{port}/proxy"


def web_viewer_url(grpc_port: int, web_port: int) -> str:
    """The web viewer's address, connected to the gRPC server on ``grpc_port``.

    ``persist=0``: the page keeps no layout of its own, so the recording's blueprint is used.
    """
    target = quote(grpc_url(grpc_port), safe="")
    return f"http://{LOOPBACK}:{web_port}/?url={target}&persist=0"


def _port(text: str, what: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: {text!r} is not a port number") from None
    if not 0 < port < 65536:
        raise argparse.ArgumentTypeError(f"{what}: {port} is not in 1..65535")
    return port


def parse_sink(text: str) -> SinkSpec:
    """Parse one ``--rerun`` value (see the module docstring).

    Raises:
        argparse.ArgumentTypeError: an unknown sink or a malformed URL, port or path.
    """
    name, sep, value = text.partition("=")
    if name == "spawn":
        return SinkSpec(
            SinkKind.SPAWN, grpc_port=_port(value, "spawn") if sep else DEFAULT_GRPC_PORT
        )
    if name == "connect":
        url = value if sep else grpc_url(DEFAULT_GRPC_PORT)
        parsed = urlparse(url)
        if parsed.scheme not in ("rerun", "rerun+http", "rerun+https") or not parsed.hostname:
            raise argparse.ArgumentTypeError(
                f"connect: {url!r} is not a Rerun gRPC URL (rerun+http://HOST:PORT/proxy)"
            )
        return SinkSpec(SinkKind.CONNECT, url=url)
    if name == "serve":
        grpc, web = DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT
        if sep:
            first, colon, second = value.partition(":")
            grpc = _port(first, "serve")
            web = _port(second, "serve") if colon else web
        if grpc == web:
            raise argparse.ArgumentTypeError("serve: the gRPC and web ports must differ")
        return SinkSpec(SinkKind.SERVE, grpc_port=grpc, web_port=web)
    path = Path(value) if name == "save" and sep else Path(text)
    if path.suffix != ".rrd":
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected spawn, connect[=URL], serve[=GRPC[:WEB]] or a PATH.rrd"
        )
    return SinkSpec(SinkKind.SAVE, path=path)


def add_rerun_argument(parser: "argparse._ActionsContainer", what: str) -> None:
    """Add the repeatable ``--rerun SINK`` option to a sub-command's parser."""
    parser.add_argument(
        "--rerun",
        type=parse_sink,
        action="append",
        default=[],
        metavar="SINK",
        help=(
            f"send {what} to Rerun (repeatable): spawn[=PORT] (native viewer), connect[=URL] "
            "(running viewer), serve[=GRPC[:WEB]] (gRPC + web viewer on 127.0.0.1), or PATH.rrd"
        ),
    )
