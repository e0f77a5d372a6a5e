"""Screenshot of the Rerun dashboard in headless Chromium, everything on 127.0.0.1.

Records a short run of the daemon against its in-process emulator (``config/emulated.yaml``,
real time, or takes ``--rrd FILE``), serves it with ``rerun --serve-web --bind 127.0.0.1``
(gRPC and web viewer on loopback only) and drives Debian's ``chromium`` through the DevTools
protocol over a pipe (no extra packages): open the web viewer, wait for its wasm to load and
the recording to arrive, capture a PNG. Chromium resolves no host name (every name maps to
"not found"), so the page's web fonts and the viewer's analytics never leave the machine.

    python tools/dashboard_snapshot.py --out docs/dashboard.png          # the README's picture
    python tools/dashboard_snapshot.py --smoke                           # CI: it renders

Exit codes: 0 screenshot taken (and, with ``--smoke``, not blank), 1 it failed, 2 no Chromium.
"""

import argparse
import base64
import contextlib
import json
import logging
import os
import shutil
import sys
import tempfile
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from exohil.telemetry.analytics import disable_rerun_analytics  # noqa: E402
from exohil.telemetry.viewer import serve_web  # noqa: E402

log = logging.getLogger("dashboard_snapshot")

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--mute-audio",
    # Loopback only: every host name is "not found" (IP literals are not looked up).
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
)


class Chromium:
    """Headless Chromium driven over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out)."""

    def __init__(self, executable: str, profile: Path, width: int, height: int) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        argv = [
            executable,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        devnull = os.open(os.devnull, os.O_RDWR)
        try:
            self.pid = os.posix_spawn(
                executable,
                argv,
                dict(os.environ),
                file_actions=[
                    (os.POSIX_SPAWN_DUP2, devnull, 0),
                    (os.POSIX_SPAWN_DUP2, devnull, 1),
                    (os.POSIX_SPAWN_DUP2, devnull, 2),
                    (os.POSIX_SPAWN_DUP2, to_browser_r, 3),
                    (os.POSIX_SPAWN_DUP2, from_browser_w, 4),
                ],
            )
        finally:
            for fd in (devnull, to_browser_r, from_browser_w):
                os.close(fd)
        self._exited = False
        self._next_id = 0
        self._buffer = b""
        self._urls: dict[str, str] = {}
        self.failed: dict[str, str] = {}
        self.width, self.height = width, height
        self.session = ""

    def call(
        self, method: str, params: dict[str, Any] | None = None, timeout_s: float = 30.0
    ) -> Any:
        """Send one command (in the attached page's session once there is one); its result."""
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if self.session and not method.startswith(("Target.", "Browser.")):
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            reply = self._read(deadline)
            params = reply.get("params", {})
            if reply.get("method") == "Network.requestWillBeSent":
                self._urls[str(params.get("requestId"))] = str(params.get("request", {}).get("url"))
            elif reply.get("method") == "Network.loadingFailed":
                url = self._urls.get(str(params.get("requestId")), "?")
                reason = params.get("blockedReason") or params.get("errorText")
                self.failed[url] = str(reason)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
        raise TimeoutError(f"{method}: no answer within {timeout_s:g} s")

    def _read(self, deadline: float) -> dict[str, Any]:
        import select  # noqa: PLC0415

        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("chromium said nothing")
            ready, _, _ = select.select([self._from_browser], [], [], remaining)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise RuntimeError("chromium closed its debugging pipe")
                self._buffer += chunk
        raw, _, self._buffer = self._buffer.partition(b"\0")
        parsed: dict[str, Any] = json.loads(raw)
        return parsed

    def open(self, url: str) -> None:
        """Open ``url`` in a new page of the given size and attach to it."""
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        attached = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})
        self.session = attached["sessionId"]
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False},
        )
        self.call("Page.enable")
        self.call("Network.enable")
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        return result.get("result", {}).get("value")

    def screenshot(self) -> bytes:
        """The page as PNG bytes."""
        data = self.call("Page.captureScreenshot", {"format": "png"})["data"]
        return base64.b64decode(data)

    def close(self) -> None:
        """Close the browser (and kill it if it does not go)."""
        with contextlib.suppress(OSError, RuntimeError, TimeoutError):
            self.call("Browser.close", timeout_s=5.0)
        deadline = time.monotonic() + 10.0
        while not self._exited and time.monotonic() < deadline:
            self._exited = os.waitpid(self.pid, os.WNOHANG)[0] != 0
            time.sleep(0.1)
        if not self._exited:
            os.kill(self.pid, 9)
            os.waitpid(self.pid, 0)
        os.close(self._to_browser)
        os.close(self._from_browser)


def record_run(folder: Path, duration_s: float) -> Path:
    """A real-time run of the daemon with its emulator (config/emulated.yaml, no control
    socket, a fresh virtual channel); the path of its recording."""
    import yaml  # noqa: PLC0415

    from exohil.config import load_config  # noqa: PLC0415
    from exohil.daemon.runner import run_daemon  # noqa: PLC0415
    from exohil.telemetry.live import TelemetryOptions  # noqa: PLC0415

    config = folder / "snapshot.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "extends": str(REPO / "config" / "emulated.yaml"),
                "bus": {"channel": f"snapshot-{uuid.uuid4().hex[:8]}"},
                "daemon": {"control_socket": None},
            }
        ),
        encoding="utf-8",
    )
    lines: list[str] = []
    code = run_daemon(
        load_config(config), config, duration_s, folder / "runs", lines.append, TelemetryOptions()
    )
    if code != 0:
        raise RuntimeError("the recorded run failed:\n" + "\n".join(lines))
    (run,) = (folder / "runs").iterdir()
    return run / "recording.rrd"


def external(failed: dict[str, str]) -> dict[str, str]:
    """Requests for other machines and why they failed: ``csp`` (the browser never sent them,
    the served page's policy forbids them) or a name-resolution error (Chromium tried: only
    its host-resolver rules stopped them)."""
    local = ("http://127.0.0.1", "http://localhost", "data:", "blob:", "about:")
    return {u: why for u, why in sorted(failed.items()) if not u.startswith(local)}


def looks_rendered(png: Path) -> tuple[bool, str]:
    """Whether the screenshot shows a dashboard, not a blank or loading page: many distinct
    colours (plot lines) over a dark background. Uses matplotlib's PNG reader if present."""
    try:
        from matplotlib import image  # noqa: PLC0415
    except ImportError:
        size = png.stat().st_size
        return size > 100_000, f"{size} bytes (matplotlib missing: size check only)"
    import numpy as np  # noqa: PLC0415

    pixels = (np.asarray(image.imread(png))[..., :3] * 255).astype(np.uint8)
    colours = len(np.unique(pixels.reshape(-1, 3) // 16, axis=0))
    saturated = pixels.max(axis=2).astype(int) - pixels.min(axis=2).astype(int) > 80
    share = float(saturated.mean())
    ok = colours > 150 and share > 0.003
    return ok, f"{pixels.shape[1]}x{pixels.shape[0]}, {colours} colours, {share:.2%} coloured"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of the tool."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="PNG to write")
    parser.add_argument("--rrd", type=Path, default=None, help="recording (default: record one)")
    parser.add_argument("--duration", type=float, default=4.0, help="armed seconds to record")
    parser.add_argument("--wait", type=float, default=20.0, help="s after the viewer started")
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--grpc-port", type=int, default=19876)
    parser.add_argument("--web-port", type=int, default=19090)
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="fail unless the page rendered and asked nothing of rerun.io (analytics)",
    )
    parser.add_argument(
        "--url-suffix", default="", help="appended to the viewer's URL (e.g. to test options)"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    disable_rerun_analytics()
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        sys.stderr.write("dashboard_snapshot: no chromium (apt-get install -y chromium)\n")
        return 2
    with tempfile.TemporaryDirectory(prefix="exohil-snapshot-") as tmp:
        work = Path(tmp)
        rrd = args.rrd if args.rrd is not None else record_run(work, args.duration)
        out: Path = args.out if args.out is not None else work / "dashboard.png"
        served = serve_web(args.grpc_port, args.web_port, [rrd.resolve()], work / "rerun.log")
        browser = Chromium(executable, work / "profile", args.width, args.height)
        try:
            browser.open(served.web_url + args.url_suffix)
            started = time.monotonic()
            while time.monotonic() - started < 60.0:
                if browser.evaluate("document.querySelector('canvas.visible') !== null"):
                    break
                time.sleep(1.0)
            else:
                text = browser.evaluate("document.body.innerText")
                (work / "failed.png").write_bytes(browser.screenshot())
                raise RuntimeError(f"the web viewer never showed its canvas; page says: {text!r}")
            log.info(
                "viewer canvas up after %.1f s; waiting %.0f s",
                time.monotonic() - started,
                args.wait,
            )
            time.sleep(args.wait)
            png = browser.screenshot()
        finally:
            browser.close()
            served.close()
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(png)
        ok, how = looks_rendered(out)
        sys.stdout.write(f"dashboard_snapshot: {out} ({how}) from {rrd}\n")
        outside = external(browser.failed)
        sys.stdout.write(
            "dashboard_snapshot: requests for other machines, none sent: "
            + (", ".join(f"{u} ({why})" for u, why in outside.items()) or "none")
            + "\n"
        )
        if args.smoke and not ok:
            sys.stderr.write("dashboard_snapshot: the screenshot looks blank\n")
            return 1
        leaked = [u for u, why in outside.items() if why != "csp"]
        if args.smoke and leaked:
            sys.stderr.write(f"dashboard_snapshot: the page tried to reach {leaked}\n")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
