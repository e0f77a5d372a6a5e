"""One daemon per bus and per control socket: exclusive ``flock`` locks on small lock files.

``exohil run`` takes, before it opens anything, an exclusive lock on ``<control socket>.lock``
(beside the socket) and, on a bus that other processes share (any interface but python-can's
in-process ``virtual`` one), on ``<lock dir>/exohil-<interface>-<channel>.lock``. A second
daemon on the same socket or bus is refused with one line naming the running one (its pid,
config, socket and bus, which the holder writes into the file).

The lock is the kernel's (``fcntl.flock``), not the file: it dies with the process that holds
it, however it dies, so a daemon killed with SIGKILL leaves a file naming a process that holds
nothing. The next daemon gets the lock, logs that it takes over from that pid (not running),
and overwrites the file. Lock files are never removed (removing one while another process
waits to open it could let two processes each lock a different file of the same name); on a
clean exit they are emptied.

The bus lock directory must be one every daemon on the machine sees: ``daemon.lock_dir``, by
default ``/run/lock`` when it is writable (world-writable and sticky on most distributions;
systemd's ``PrivateTmp=`` hides ``/tmp`` from a service) and the system temporary folder
otherwise.

Imperative shell: file I/O and the process table, nothing else.
"""

import contextlib
import fcntl
import json
import logging
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from exohil.errors import ExohilError

log = logging.getLogger(__name__)

_SHARED_LOCK_DIR = Path("/run/lock")


class AlreadyRunningError(ExohilError):
    """Another daemon holds the control socket or the bus; the message names it."""


def default_lock_dir() -> Path:
    """``/run/lock`` when this process may create files there, else the temporary folder."""
    if os.access(_SHARED_LOCK_DIR, os.W_OK | os.X_OK):
        return _SHARED_LOCK_DIR
    return Path(tempfile.gettempdir())


def bus_lock_path(lock_dir: Path, interface: str, channel: str) -> Path:
    """The lock file of one bus (``/`` and other odd characters of the channel replaced)."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in f"{interface}-{channel}")
    return lock_dir / f"exohil-{safe}.lock"


def socket_lock_path(socket: Path) -> Path:
    """The lock file beside a control socket."""
    return socket.with_name(socket.name + ".lock")


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a running process (a zombie, killed but not yet reaped, is not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    return True


def describe_holder(text: str) -> str:
    """The holder a lock file names, as ``pid N, config F, control socket S, bus B``."""
    try:
        holder = json.loads(text)
    except ValueError:
        holder = None
    if not isinstance(holder, dict):
        return "a process that left no details"
    parts = [f"pid {holder.get('pid')}"]
    for key, label in (("config", "config"), ("socket", "control socket"), ("bus", "bus")):
        if holder.get(key):
            parts.append(f"{label} {holder[key]}")
    if holder.get("started"):
        parts.append(f"since {holder['started']}")
    return ", ".join(parts)


def _holder_field(text: str, key: str) -> object:
    with contextlib.suppress(ValueError, TypeError, AttributeError):
        return json.loads(text).get(key)
    return None


@dataclass
class InstanceLock:
    """An exclusive lock on one lock file, held until :meth:`release` (or the process ends).

    Args:
        path: The lock file (created, mode 0644, if missing).
        what: What it guards, for messages (``control socket runs/exohil.sock``).
    """

    path: Path
    what: str
    _fd: int | None = field(default=None, init=False)

    def acquire(self, holder: dict[str, object]) -> None:
        """Take the lock and write ``holder`` (with this pid) into the file.

        Raises:
            AlreadyRunningError: another process holds it (the message names that process).
            ExohilError: the lock file cannot be created.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise ExohilError(
                f"cannot open or create the lock file {self.path}: {exc.strerror} "
                "(another user's daemon? set daemon.lock_dir to a folder every operator can write)"
            ) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            text = _read(fd)
            os.close(fd)
            socket = _holder_field(text, "socket") or "SOCKET"
            raise AlreadyRunningError(
                f"another exohil daemon ({describe_holder(text)}) holds the {self.what} "
                f"(lock {self.path}): stop it first (exohil ctl --socket {socket} stop), or "
                "give this one another bus or daemon.control_socket"
            ) from None
        pid = _holder_field(_read(fd), "pid")
        if isinstance(pid, int) and pid != os.getpid():
            state = "still running but not holding it" if _alive(pid) else "not running"
            log.warning(
                "%s: taking over a stale lock %s left by pid %d (%s)",
                self.what,
                self.path,
                pid,
                state,
            )
        data = json.dumps({"pid": os.getpid()} | holder).encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data + b"\n", 0)
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        """Empty the file and drop the lock; safe to call twice."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing the only descriptor releases the flock


def _read(fd: int) -> str:
    return os.pread(fd, 4096, 0).decode(errors="replace").strip()


@dataclass
class DaemonLocks:
    """The locks one daemon holds (socket, bus), released together."""

    locks: list[InstanceLock] = field(default_factory=list)

    def release(self) -> None:
        """Release every lock; safe to call twice."""
        while self.locks:
            self.locks.pop().release()


def acquire_daemon_locks(
    *,
    config_path: Path,
    control_socket: Path | None,
    interface: str,
    channel: str,
    lock_dir: Path | None,
) -> DaemonLocks:
    """Lock the control socket and (on a shared bus) the bus for this daemon.

    Args:
        config_path: The daemon's config file (written into the lock files).
        control_socket: The ``exohil ctl`` socket (None: no socket lock).
        interface: ``bus.interface``; ``virtual`` (in-process) buses are not locked: no other
            process can reach them.
        channel: ``bus.channel``.
        lock_dir: ``daemon.lock_dir`` (None: :func:`default_lock_dir`).

    Raises:
        AlreadyRunningError: another daemon holds the socket or the bus (nothing is held then).
    """
    holder: dict[str, object] = {
        "config": str(config_path.resolve()),
        "socket": None if control_socket is None else str(control_socket.resolve()),
        "bus": f"{interface}:{channel}",
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    wanted: list[InstanceLock] = []
    if control_socket is not None:
        wanted.append(
            InstanceLock(socket_lock_path(control_socket), f"control socket {control_socket}")
        )
    if interface != "virtual":
        folder = default_lock_dir() if lock_dir is None else lock_dir
        wanted.append(
            InstanceLock(bus_lock_path(folder, interface, channel), f"bus {interface}:{channel}")
        )
    held = DaemonLocks()
    try:
        for lock in wanted:
            lock.acquire(holder)
            held.locks.append(lock)
    except BaseException:
        held.release()
        raise
    return held
