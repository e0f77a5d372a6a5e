"""Motor thermal constants (``drives/motor_thermal.py``): parsing with dotted-key errors, and
the first-order winding model's exact step."""

import math
from pathlib import Path

import pytest
import yaml

from drives.errors import DriveConfigError
from drives.motor_thermal import MotorThermal, motor_thermal_from_dict, thermal_presets_from_dict

CONFIG = Path(__file__).resolve().parents[2] / "config" / "motors" / "thermal.yaml"
AK10_9 = MotorThermal(0.15, 0.86, 1.0, 300.0, 100.0)


def test_the_shipped_presets_parse_and_cover_the_shipped_configs_motors() -> None:
    presets = thermal_presets_from_dict(yaml.safe_load(CONFIG.read_text(encoding="utf-8")))
    assert presets["AK10-9-v1.1"] == AK10_9
    assert {"AK80-9", "emulated-cst", "emulated-cst-65nm"} <= set(presets)


def test_copper_loss_and_the_exact_first_order_step() -> None:
    """P = R (τ/k_t)²: 8.6 N·m → 10 A → 15 W. From ambient, after one time constant the rise
    is (1 − 1/e) of R_th·P = 15 K; the step is exact, so one step of τ equals 300 steps of 1 s."""
    assert AK10_9.copper_loss_w(8.6) == pytest.approx(15.0)
    one = AK10_9.step_c(25.0, 25.0, 8.6, 300.0)
    assert one == pytest.approx(25.0 + 15.0 * (1.0 - math.exp(-1.0)))
    t = 25.0
    for _ in range(300):
        t = AK10_9.step_c(t, 25.0, 8.6, 1.0)
    assert t == pytest.approx(one, rel=1e-12)
    assert AK10_9.step_c(80.0, 25.0, 0.0, 1e9) == pytest.approx(25.0)  # cools to ambient


@pytest.mark.parametrize(
    ("entry", "key"),
    [
        ({"torque_constant_nm_per_a": 1.0}, "m.loss_resistance_ohm"),  # the first missing
        (
            {
                "loss_resistance_ohm": 0.1,
                "torque_constant_nm_per_a": 1.0,
                "thermal_resistance_k_per_w": 1.0,
                "thermal_time_constant_s": 1.0,
                "max_winding_c": 90.0,
                "extra": 1,
            },
            "m.extra",
        ),
        (
            {
                "loss_resistance_ohm": 0.0,
                "torque_constant_nm_per_a": 1.0,
                "thermal_resistance_k_per_w": 1.0,
                "thermal_time_constant_s": 1.0,
                "max_winding_c": 90.0,
            },
            "m.loss_resistance_ohm",
        ),
        (
            {
                "loss_resistance_ohm": 0.1,
                "torque_constant_nm_per_a": "1",
                "thermal_resistance_k_per_w": 1.0,
                "thermal_time_constant_s": math.nan,
                "max_winding_c": 90.0,
            },
            "m.thermal_time_constant_s",  # checked in sorted order: NaN before the string
        ),
    ],
)
def test_bad_entries_name_the_key(entry: dict[str, object], key: str) -> None:
    with pytest.raises(DriveConfigError) as caught:
        motor_thermal_from_dict(entry, "m")
    assert caught.value.field == key
