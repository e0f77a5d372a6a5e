"""Screenshot of the Rerun dashboard in headless Chromium, everything on 127.0.0.1.

Records a short run of the daemon against its in-process emulator (``config/emulated.yaml``,
real time, or takes ``--rrd FILE``), serves it with ``rerun --serve-web --bind 127.0.0.1``
(gRPC and web viewer on loopback only) and drives Debian's ``chromium`` through the DevTools
protocol over a pipe (no extra packages): open the web viewer, wait for its wasm to load and
the recording to arrive, capture a PNG. Chromium resolves no host name (every name maps to
"not found"), so the page's web fonts and the viewer's analytics never leave the machine.

    python tools/dashboard_snapshot.py --out docs/dashboard.png          # the README's picture
    python tools/dashboard_snapshot.py --faulted --out docs/dashboard_faulted.png
    python tools/dashboard_snapshot.py --smoke                           # CI: both render

``--faulted`` records a run that faults and recovers, driven through the control socket as an
operator would: joint 2's drive reports an over-temperature fault (the emulator's
``drive_fault``) while armed, the daemon safe-stops, the drive fault clears, the operator resets
and re-arms (resetting again if the loaded machine trips the loop's own checks meanwhile).
``--smoke`` takes both runs, and checks the faulted recording's layout from the recording
itself (:func:`check_faulted_layout`: the FAULT lane, the fault and the operator's
requests in the event log, the controlled series broken across the gap, the limit lines and
per-second series present) as well as that each screenshot rendered.

Exit codes: 0 screenshot taken (and, with ``--smoke``, not blank), 1 it failed, 2 no Chromium.
"""

import argparse
import base64
import contextlib
import json
import logging
import os
import shutil
import signal
import sys
import tempfile
import threading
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

#: After ``--wait``, a blank screenshot is taken again every 5 s for up to this long, s.
RENDER_RETRY_S = 60.0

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


def _snapshot_config(folder: Path, socket: Path | None) -> Path:
    import yaml  # noqa: PLC0415

    folder.mkdir(parents=True, exist_ok=True)
    config = folder / "snapshot.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "extends": str(REPO / "config" / "emulated.yaml"),
                "bus": {"channel": f"snapshot-{uuid.uuid4().hex[:8]}"},
                "daemon": {"control_socket": None if socket is None else str(socket)},
            }
        ),
        encoding="utf-8",
    )
    return config


def record_run(folder: Path, duration_s: float) -> Path:
    """A real-time run of the daemon with its emulator (config/emulated.yaml, no control
    socket, a fresh virtual channel); the path of its recording."""
    from exohil.config import load_config  # noqa: PLC0415
    from exohil.daemon.runner import run_daemon  # noqa: PLC0415
    from exohil.telemetry.live import TelemetryOptions  # noqa: PLC0415

    config = _snapshot_config(folder, None)
    lines: list[str] = []
    code = run_daemon(
        load_config(config), config, duration_s, folder / "runs", lines.append, TelemetryOptions()
    )
    if code != 0:
        raise RuntimeError("the recorded run failed:\n" + "\n".join(lines))
    (run,) = (folder / "runs").iterdir()
    return run / "recording.rrd"


def _operator(socket: Path, steps: list[str], stop: threading.Event, armed_s: float) -> None:
    """The faulted run's operator, through the control socket (retrying while the daemon
    says not yet); ``steps`` collects what happened. Ends the run with SIGINT (the daemon's
    controlled stop) ``armed_s`` after the re-arm."""
    from exohil.jsonline import request  # noqa: PLC0415

    def ask(message: dict[str, object], until: str, within_s: float) -> None:
        deadline = time.monotonic() + within_s
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                request(socket, message)
            except OSError:
                time.sleep(0.2)
                continue
            status = request(socket, {"cmd": "status"}).get("status")
            mode = status.get("mode") if isinstance(status, dict) else None
            if mode == until:
                steps.append(f"{message} -> {mode}")
                return
            time.sleep(0.3)
        steps.append(f"{message}: the daemon never reached {until}")

    try:
        ask({"cmd": "status"}, "armed", 30.0)
        time.sleep(1.5)
        fault = {"cmd": "fault", "fault": "drive_fault", "joint": 2}
        ask(fault | {"kind": "over_temperature"}, "fault", 10.0)
        time.sleep(1.0)
        ask(fault | {"kind": "none"}, "fault", 5.0)
        time.sleep(0.5)
        ask({"cmd": "reset", "acknowledge": True}, "ready", 10.0)
        time.sleep(1.0)
        # a loaded machine can trip the loop's own checks meanwhile: reset again until armed
        deadline = time.monotonic() + 30.0
        while not stop.is_set() and time.monotonic() < deadline:
            status = request(socket, {"cmd": "status"}).get("status")
            mode = status.get("mode") if isinstance(status, dict) else None
            if mode == "armed":
                steps.append("re-armed")
                break
            cmd: dict[str, object] = (
                {"cmd": "arm"} if mode == "ready" else {"cmd": "reset", "acknowledge": True}
            )
            request(socket, cmd)
            time.sleep(0.5)
        else:
            steps.append("re-arm: the daemon never reached armed")
        time.sleep(armed_s)
    finally:
        os.kill(os.getpid(), signal.SIGINT)  # the daemon's controlled stop, as Ctrl-C


def record_faulted_run(folder: Path, duration_s: float) -> Path:
    """A real-time run that faults and recovers (see the module docstring); the path of its
    recording.

    Raises:
        RuntimeError: the operator's steps did not happen (the daemon never faulted, reset or
            re-armed).
    """
    from exohil.config import load_config  # noqa: PLC0415
    from exohil.daemon.runner import run_daemon  # noqa: PLC0415
    from exohil.telemetry.live import TelemetryOptions  # noqa: PLC0415

    socket = folder / "exohil.sock"
    config = _snapshot_config(folder, socket)
    steps: list[str] = []
    stop = threading.Event()
    operator = threading.Thread(
        target=_operator, args=(socket, steps, stop, duration_s), daemon=True
    )
    operator.start()
    lines: list[str] = []
    try:
        run_daemon(
            load_config(config),
            config,
            None,
            folder / "runs",
            lines.append,
            TelemetryOptions(),
        )
    finally:
        stop.set()
        operator.join(10.0)
    failed = [s for s in steps if "never" in s]
    if len(steps) < 5 or failed:
        raise RuntimeError(f"the faulted run did not go as scripted: {steps}\n" + "\n".join(lines))
    log.info("faulted run: %s", "; ".join(steps))
    (run,) = (folder / "runs").iterdir()
    return run / "recording.rrd"


def check_faulted_layout(rrd: Path) -> list[str]:
    """What the faulted run's dashboard must show, read from its recording; the problems."""
    from collections import defaultdict  # noqa: PLC0415

    from rerun.chunk import RrdReader  # noqa: PLC0415

    texts: list[str] = []
    states: list[str] = []
    cleared: dict[str, int] = defaultdict(int)
    entities: set[str] = set()
    for chunk in RrdReader(rrd).stream():
        path = chunk.entity_path.lstrip("/")
        entities.add(path)
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "TextLog:text" in names:
            texts += [str(v[0]) for v in batch.column("TextLog:text").to_pylist()]
        if "StateChange:state" in names:
            states += [str(v[0]) for v in batch.column("StateChange:state").to_pylist()]
        if "Clear:is_recursive" in names:
            cleared[path] += chunk.num_rows
    problems = []
    if "fault" not in states or states.count("armed") < 2:
        problems.append(f"mode lane: expected armed, fault, ..., armed again; got {states}")
    if not any(t.startswith("FAULT drive_fault (joint 2)") for t in texts):
        problems.append("event log: no drive fault on joint 2")
    for wanted in ("operator reset", "operator arm"):
        if not any(t.startswith(wanted) for t in texts):
            problems.append(f"event log: no '{wanted}' entry")
    for path in ("joint1/position/q_d", "joint1/surface/S", "adaptive/d_hat"):
        if cleared[path] < 1:
            problems.append(f"{path}: not broken across the fault (no Clear)")
    for path in (
        "joint1/position/limits",
        "joint1/torque/limits",
        "loop/per_second",
        "bus/rate",
        "safety/clamps",
    ):
        if path not in entities:
            problems.append(f"{path}: missing")
    return problems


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
        "--faulted",
        action="store_true",
        help="record a run that faults, is reset and re-armed (operator through the socket)",
    )
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="take a plain and a faulted run; fail unless both pages rendered, asked nothing "
        "of rerun.io (analytics) and the faulted recording has the expected layout",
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
        if args.rrd is not None:
            runs = [("given", args.rrd)]
        elif args.smoke:
            runs = [
                ("plain", record_run(work / "plain", args.duration)),
                ("faulted", record_faulted_run(work / "faulted", args.duration)),
            ]
        elif args.faulted:
            runs = [("faulted", record_faulted_run(work / "faulted", args.duration))]
        else:
            runs = [("plain", record_run(work / "plain", args.duration))]
        code = 0
        for label, rrd in runs:
            out = args.out if args.out is not None and len(runs) == 1 else work / f"{label}.png"
            code = max(code, _snapshot(args, executable, work / label, rrd, out))
            if label == "faulted":
                problems = check_faulted_layout(rrd)
                for problem in problems:
                    sys.stderr.write(f"dashboard_snapshot: faulted layout: {problem}\n")
                sys.stdout.write(
                    "dashboard_snapshot: faulted layout "
                    + ("as expected\n" if not problems else f"{len(problems)} problems\n")
                )
                if args.smoke and problems:
                    code = 1
    return code


def _snapshot(args: argparse.Namespace, executable: str, work: Path, rrd: Path, out: Path) -> int:
    """Serve ``rrd``, screenshot the page into ``out``; 1 if ``--smoke`` finds it wanting."""
    work.mkdir(parents=True, exist_ok=True)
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
            "viewer canvas up after %.1f s; waiting %.0f s", time.monotonic() - started, args.wait
        )
        time.sleep(args.wait)
        out.parent.mkdir(parents=True, exist_ok=True)
        # a loaded machine can take longer to draw: look again, up to RENDER_RETRY_S more
        retry_until = time.monotonic() + RENDER_RETRY_S
        while True:
            out.write_bytes(browser.screenshot())
            ok, how = looks_rendered(out)
            if ok or time.monotonic() > retry_until:
                break
            log.info("the screenshot looks blank so far (%s); looking again in 5 s", how)
            time.sleep(5.0)
    finally:
        browser.close()
        served.close()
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
