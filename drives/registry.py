"""Registry of drive protocols: name → codec factory.

Built-in protocols are ``"mit"`` (:mod:`drives.mit`) and ``"cia402"`` (:mod:`drives.cia402`).
Third-party packages add protocols through the ``exohil.drives`` entry point group, each entry
point naming a :data:`~drives.codec.CodecFactory` (a callable taking the plain config mapping)::

    [project.entry-points."exohil.drives"]
    odrive = "exohil_odrive.codec:codec_from_dict"

Built-in names cannot be shadowed. Entry points are discovered when a name is looked up (the
registry holds no mutable state); discovery reads installed package metadata, so call it once
at start-up, from the composition root.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from importlib import metadata
from types import MappingProxyType
from typing import Final

from drives import cia402, mit
from drives.codec import CodecFactory, DriveCodec
from drives.errors import DriveError, UnknownCodecError

__all__ = [
    "BUILTIN_CODECS",
    "ENTRY_POINT_GROUP",
    "available_codecs",
    "build_codec",
    "get_codec",
]

ENTRY_POINT_GROUP: Final = "exohil.drives"

BUILTIN_CODECS: Final[Mapping[str, CodecFactory]] = MappingProxyType(
    {
        mit.PROTOCOL: mit.codec_from_dict,
        cia402.PROTOCOL: cia402.codec_from_dict,
    }
)
"""The built-in protocols (read-only)."""


def _discover(entry_points: Iterable[metadata.EntryPoint] | None) -> list[metadata.EntryPoint]:
    if entry_points is None:
        return list(metadata.entry_points(group=ENTRY_POINT_GROUP))
    return [ep for ep in entry_points if ep.group == ENTRY_POINT_GROUP]


def available_codecs(
    *, entry_points: Iterable[metadata.EntryPoint] | None = None
) -> tuple[str, ...]:
    """Return every registered protocol name, sorted.

    Args:
        entry_points: Entry points to consider instead of the installed ones (tests).
    """
    names = set(BUILTIN_CODECS)
    names.update(ep.name for ep in _discover(entry_points))
    return tuple(sorted(names))


def get_codec(
    name: str, *, entry_points: Iterable[metadata.EntryPoint] | None = None
) -> CodecFactory:
    """Return the codec factory registered under ``name``.

    Args:
        name: Protocol name.
        entry_points: Entry points to consider instead of the installed ones (tests).

    Raises:
        UnknownCodecError: No such name; the message lists the known names.
        DriveError: The name is registered by more than one entry point, shadows a built-in,
            or its entry point fails to load or is not callable.
    """
    discovered = _discover(entry_points)
    matches = [ep for ep in discovered if ep.name == name]
    builtin = BUILTIN_CODECS.get(name)
    if builtin is not None:
        if matches:
            raise DriveError(
                f"entry point {matches[0].value!r} shadows the built-in drive codec {name!r}"
            )
        return builtin
    if not matches:
        known = sorted({*BUILTIN_CODECS, *(ep.name for ep in discovered)})
        raise UnknownCodecError(name, known)
    if len(matches) > 1:
        values = ", ".join(sorted(ep.value for ep in matches))
        raise DriveError(f"drive codec {name!r} is registered more than once: {values}")
    try:
        factory = matches[0].load()
    except Exception as exc:  # any import-time failure of a plugin
        raise DriveError(f"drive codec {name!r} failed to load from {matches[0].value!r}") from exc
    if not callable(factory):
        raise DriveError(f"drive codec {name!r} entry point {matches[0].value!r} is not callable")
    result: CodecFactory = factory
    return result


def build_codec(
    name: str,
    config: Mapping[str, object],
    *,
    entry_points: Iterable[metadata.EntryPoint] | None = None,
) -> DriveCodec:
    """Look up ``name`` and build its codec from the plain ``config`` mapping.

    Raises:
        UnknownCodecError: No such name.
        DriveConfigError: ``config`` is invalid (dotted key path in ``field``).
        DriveError: The factory did not return a :class:`~drives.codec.DriveCodec`.
    """
    codec = get_codec(name, entry_points=entry_points)(config)
    if not isinstance(codec, DriveCodec):
        raise DriveError(f"drive codec {name!r} factory returned {type(codec).__name__}")
    return codec
