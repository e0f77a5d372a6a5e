"""The segments of a long run's files: ``can.log``, ``can.001.log``, ``can.002.log`` … (no I/O
beyond checking which files exist).

The telemetry process starts new files every ``telemetry.segment_minutes`` of run time
(:mod:`exohil.telemetry.process`): segment 0 is the file itself, segment ``n`` is
``stem.NNN.suffix`` beside it. Readers of a run folder take every segment, in order.
"""

import re
from pathlib import Path

_LATER = re.compile(r"^(?P<stem>.+)\.(?P<index>\d{3})$")


def segment_path(path: Path, index: int) -> Path:
    """The ``index``-th segment of a file: the file itself for 0, else ``stem.NNN.suffix``."""
    return path if index == 0 else path.with_name(f"{path.stem}.{index:03d}{path.suffix}")


def segment_paths(path: Path) -> list[Path]:
    """``path`` and the later segments beside it that exist, in order (up to the first one
    missing)."""
    paths = [path]
    while (following := segment_path(path, len(paths))).is_file():
        paths.append(following)
    return paths


def first_segment(path: Path) -> Path | None:
    """The first segment of the run ``path`` is a later segment of (``can.log`` for
    ``can.002.log``, when it exists beside it); None: ``path`` is no later segment."""
    later = _LATER.match(path.stem)
    if later is None or int(later["index"]) == 0:
        return None
    first = path.with_name(f"{later['stem']}{path.suffix}")
    return first if first.is_file() else None
