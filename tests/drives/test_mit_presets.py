"""MIT presets (config/motors/mit.yaml) and their validation naming the bad key."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from drives.errors import DriveConfigError
from drives.mit import ValueRange, mit_presets_from_dict, mit_ranges_from_dict

PRESETS_FILE = Path(__file__).resolve().parents[2] / "config" / "motors" / "mit.yaml"


def load() -> Any:
    return yaml.safe_load(PRESETS_FILE.read_text(encoding="utf-8"))


# (model, position, velocity, torque) from the vendors' range tables (config/motors/mit.yaml).
TABLE = [
    ("AK80-9", 12.5, 50.0, 18.0),
    ("AK80-9-v1.1", 12.5, 22.5, 18.0),
    ("AK80-9-v2.0", 12.5, 25.64, 18.0),
    ("AK80-6-v1.0", 95.5, 45.0, 18.0),
    ("AK80-6-v1.1", 12.5, 22.5, 12.0),
    ("AK80-6-v2.0", 12.5, 76.0, 12.0),
    ("AK10-9-v1.1", 12.5, 50.0, 65.0),
    ("AK60-6", 12.5, 50.0, 15.0),
    ("AK70-10", 12.5, 50.0, 25.0),
    ("AK80-64", 12.5, 8.0, 144.0),
]


@pytest.mark.parametrize(("model", "position", "velocity", "torque"), TABLE)
def test_presets_match_the_reference_table(
    model: str, position: float, velocity: float, torque: float
) -> None:
    preset = mit_presets_from_dict(load())[model]
    assert preset.ranges.position_rad == ValueRange(-position, position)
    assert preset.ranges.velocity_rad_s == ValueRange(-velocity, velocity)
    assert preset.ranges.command_torque_nm == ValueRange(-torque, torque)
    assert preset.ranges.reply_torque_nm == ValueRange(-torque, torque)
    assert preset.ranges.kp_nm_per_rad == ValueRange(0.0, 500.0)
    assert preset.ranges.kd_nm_s_per_rad == ValueRange(0.0, 5.0)
    assert preset.reply_bytes in (6, 7, 8)


def test_every_preset_is_in_the_table() -> None:
    assert set(mit_presets_from_dict(load())) == {row[0] for row in TABLE}


def good_ranges() -> dict[str, Any]:
    return copy.deepcopy(load()["AK80-9"]["ranges"])


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.update(spin_rad=[0, 1]), "ranges.spin_rad"),
        (lambda d: d.pop("position_rad"), "ranges.position_rad"),
        (lambda d: d.update(position_rad=[1.0, -1.0]), "ranges.position_rad"),
        (lambda d: d.update(position_rad=[1.0, 1.0]), "ranges.position_rad"),
        (lambda d: d.update(position_rad=[-1.0, 1.0, 2.0]), "ranges.position_rad"),
        (lambda d: d.update(position_rad=-1.0), "ranges.position_rad"),
        (lambda d: d.update(velocity_rad_s=["-50", 50]), "ranges.velocity_rad_s[0]"),
        (lambda d: d.update(velocity_rad_s=[-50, True]), "ranges.velocity_rad_s[1]"),
        (lambda d: d.update(velocity_rad_s=[-math.inf, 50]), "ranges.velocity_rad_s[0]"),
        (lambda d: d.update(velocity_rad_s=[-50, math.nan]), "ranges.velocity_rad_s[1]"),
        (lambda d: d.update(kp_nm_per_rad=[-1.0, 500.0]), "ranges.kp_nm_per_rad"),
        (lambda d: d.update(kd_nm_s_per_rad=[-1.0, 5.0]), "ranges.kd_nm_s_per_rad"),
        (lambda d: d.update(command_torque_nm=[-1, 1]), "ranges.command_torque_nm"),
        (lambda d: d.pop("torque_nm"), "ranges.command_torque_nm"),
        (
            lambda d: d.update(command_torque_nm=d.pop("torque_nm")),
            "ranges.reply_torque_nm",
        ),
    ],
)
def test_ranges_dict_errors_name_the_key(edit: Any, field: str) -> None:
    bad = good_ranges()
    edit(bad)
    with pytest.raises(DriveConfigError) as info:
        mit_ranges_from_dict(bad, "ranges")
    assert info.value.field == field
    assert field in str(info.value)


def test_ranges_with_separate_reply_torque() -> None:
    bad = good_ranges()
    del bad["torque_nm"]
    bad.update(command_torque_nm=[-18, 18], reply_torque_nm=[-20, 20])
    ranges = mit_ranges_from_dict(bad)
    assert ranges.command_torque_nm == ValueRange(-18.0, 18.0)
    assert ranges.reply_torque_nm == ValueRange(-20.0, 20.0)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d["AK80-9"].pop("source"), "AK80-9.source"),
        (lambda d: d["AK80-9"].update(source=3), "AK80-9.source"),
        (lambda d: d["AK80-9"].update(reply_bytes=9), "AK80-9.reply_bytes"),
        (lambda d: d["AK80-9"].update(reply_bytes=8.0), "AK80-9.reply_bytes"),
        (lambda d: d["AK80-9"].update(firmware="x"), "AK80-9.firmware"),
        (lambda d: d["AK60-6"]["ranges"].pop("kd_nm_s_per_rad"), "AK60-6.ranges.kd_nm_s_per_rad"),
        (lambda d: d.update(AK99=[]), "AK99"),
        (lambda d: d["AK80-9"].update(ranges=None), "AK80-9.ranges"),
    ],
)
def test_presets_dict_errors_name_the_key(edit: Any, field: str) -> None:
    document = load()
    edit(document)
    with pytest.raises(DriveConfigError) as info:
        mit_presets_from_dict(document)
    assert info.value.field == field


@pytest.mark.parametrize("document", [None, [], {}, {1: {}}])
def test_presets_document_must_be_a_mapping_of_presets(document: Any) -> None:
    with pytest.raises(DriveConfigError):
        mit_presets_from_dict(document)
