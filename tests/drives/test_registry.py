"""Registry: built-ins, entry-point plugins, clear errors."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import pytest

from drives import cia402, mit
from drives.codec import DriveCodec
from drives.errors import DriveError, UnknownCodecError
from drives.registry import (
    BUILTIN_CODECS,
    ENTRY_POINT_GROUP,
    available_codecs,
    build_codec,
    get_codec,
)

MIT_CONFIG = {
    "drives": [
        {
            "driver_id": 1,
            "ranges": {
                "position_rad": [-12.5, 12.5],
                "velocity_rad_s": [-50, 50],
                "torque_nm": [-18, 18],
                "kp_nm_per_rad": [0, 500],
                "kd_nm_s_per_rad": [0, 5],
            },
        }
    ]
}
CIA402_CONFIG = {
    "drives": [{"node_id": 1, "scaling": {"rated_torque_nm": 1, "counts_per_rev": 4096}}]
}


def plugin(name: str, value: str, group: str = ENTRY_POINT_GROUP) -> EntryPoint:
    return EntryPoint(name=name, value=value, group=group)


def test_builtins() -> None:
    assert get_codec("mit", entry_points=[]) is mit.codec_from_dict
    assert get_codec("cia402", entry_points=[]) is cia402.codec_from_dict
    assert set(BUILTIN_CODECS) == {"mit", "cia402"}
    with pytest.raises(TypeError):
        BUILTIN_CODECS["x"] = mit.codec_from_dict  # type: ignore[index]


def test_installed_environment_lookup() -> None:
    """Real entry-point discovery runs (whatever plugins are installed) and keeps built-ins."""
    assert {"mit", "cia402"} <= set(available_codecs())
    assert get_codec("mit") is mit.codec_from_dict


@pytest.mark.parametrize(("name", "config"), [("mit", MIT_CONFIG), ("cia402", CIA402_CONFIG)])
def test_build_codec(name: str, config: dict[str, object]) -> None:
    codec = build_codec(name, config, entry_points=[])
    assert isinstance(codec, DriveCodec)
    assert codec.protocol == name


def test_unknown_name_lists_known_names() -> None:
    with pytest.raises(UnknownCodecError) as info:
        get_codec("odrive", entry_points=[plugin("moteus", "drives.mit:codec_from_dict")])
    assert isinstance(info.value, LookupError)
    assert info.value.known == ("cia402", "mit", "moteus")
    assert "'odrive'" in str(info.value)
    assert "cia402, mit, moteus" in str(info.value)


def test_entry_point_plugin() -> None:
    points = [
        plugin("ak-alias", "drives.mit:codec_from_dict"),
        plugin("ignored", "drives.mit:codec_from_dict", group="other.group"),
    ]
    assert available_codecs(entry_points=points) == ("ak-alias", "cia402", "mit")
    assert get_codec("ak-alias", entry_points=points) is mit.codec_from_dict
    assert build_codec("ak-alias", MIT_CONFIG, entry_points=points).protocol == "mit"
    with pytest.raises(UnknownCodecError):
        get_codec("ignored", entry_points=points)


@pytest.mark.parametrize(
    ("points", "name", "message"),
    [
        ([plugin("mit", "drives.cia402:codec_from_dict")], "mit", "shadows"),
        (
            [
                plugin("x", "drives.mit:codec_from_dict"),
                plugin("x", "drives.cia402:codec_from_dict"),
            ],
            "x",
            "more than once",
        ),
        ([plugin("x", "drives.mit:PROTOCOL")], "x", "not callable"),
        ([plugin("x", "drives.no_such_module:factory")], "x", "failed to load"),
    ],
)
def test_broken_plugins(points: list[EntryPoint], name: str, message: str) -> None:
    with pytest.raises(DriveError) as info:
        get_codec(name, entry_points=points)
    assert message in str(info.value)
    assert not isinstance(info.value, UnknownCodecError)


def test_failed_load_keeps_the_cause() -> None:
    with pytest.raises(DriveError) as info:
        get_codec("x", entry_points=[plugin("x", "drives.no_such_module:factory")])
    assert isinstance(info.value.__cause__, ImportError)


def test_factory_must_return_a_codec() -> None:
    with pytest.raises(DriveError) as info:
        build_codec("x", {}, entry_points=[plugin("x", "builtins:dict")])
    assert "returned dict" in str(info.value)
