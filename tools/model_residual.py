"""How far the true arm's acceleration strays from the nominal model's: b for the stuck check.

Runs a shipped emulated config in lockstep (the daemon and its in-process emulator,
``tools/campaign_rig.py``) with each controller and, every tick whose torque on the bus is a
torque command, compares the emulator's true acceleration over the period (Δq̇_true / Δt) with
the interval the stuck-encoder check allows before its constant margin
(:func:`exohil.reachable.acceleration_bounds`: the nominal model at the believed state for
every torque between the last two commands, widened by the structured allowance's terms
``model_mass_error·|M⁻¹τ| + |M⁻¹|·model_torque_error_nm`` without its margin b0; with both
0, the model alone). It prints the worst excess per joint (rad/s²: what b, or b0, must
cover),
the tick and mode where it happened, and the check's own closest approach to a trip (the
largest frozen-reading displacement bound against ``stuck_stop_distance_rad``). The check is
kept from tripping while measuring (b = 10⁶ rad/s²) unless ``--check`` is given.

Usage: python tools/model_residual.py [--configs emulated.yaml,...]
[--controllers antsmc,gravity] [--seconds 60] [--check]
"""

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from campaign_rig import Rig, build_rig, scratch_folder

from exohil.modes import ENABLED_MODES, Event, Mode
from exohil.plant import PlantState
from exohil.reachable import Limits, acceleration_bounds
from exohil.safety import FEEDBACK_FAULTS

CONFIGS = (
    "emulated.yaml",
    "emulated_cia402.yaml",
    "emulated_human_arm.yaml",
    "emulated_human_arm_cia402.yaml",
)
CONTROLLERS = ("antsmc", "rntsmc", "mobayen", "ctc", "gravity")
#: b while measuring: wide enough that the check never trips.
UNBOUNDED_RAD_S2 = 1e6


@dataclass
class Residual:
    """The worst excess of one run, and where (per joint)."""

    excess_rad_s2: list[float]
    where: list[str]
    closest_rad: float = 0.0
    ticks: int = 0
    faults: str = ""


class _Period(NamedTuple):
    """What one tick left for the next: the true state, the torques, whether they went out as
    torque commands."""

    state: PlantState
    latest_nm: tuple[float, float]
    before_nm: tuple[float, float]
    commanding: bool


def _watch(rig: Rig, out: Residual) -> None:
    core = rig.daemon.core
    dt = core.dt_s
    previous: list[_Period] = []

    safety = core.safety
    terms = safety.model_mass_error != 0.0 or safety.model_torque_error_nm != (0.0, 0.0)
    structured = Limits(
        (math.inf, math.inf) if terms else (0.0, 0.0),  # the terms uncapped, or the model
        safety.feedback_velocity_tolerance_rad_s,
        safety.stuck_stop_distance_rad,
        safety.stuck_encoder_ticks,
        mass_error=safety.model_mass_error,
        torque_error_nm=safety.model_torque_error_nm,
        margin_rad_s2=(0.0, 0.0),
    )

    def on_tick(r: Rig) -> None:
        state = r.emulator.state
        fb0, fb1 = core.feedback
        last = previous[-1] if previous else None
        if last is not None and last.commanding and fb0.fresh and fb1.fresh and core.arm:
            ranges = acceleration_bounds(
                structured,
                core.arm,
                (fb0.position_rad, fb1.position_rad),
                (fb0.velocity_rad_s, fb1.velocity_rad_s),
                last.latest_nm,
                last.before_nm,
            )
            w_before = (last.state.w1_rad_s, last.state.w2_rad_s)
            for j, w in enumerate((state.w1_rad_s, state.w2_rad_s)):
                a_true = (w - w_before[j]) / dt
                lo, hi = ranges[j]
                excess = max(lo - a_true, a_true - hi, 0.0)
                if excess > out.excess_rad_s2[j]:
                    out.excess_rad_s2[j] = excess
                    out.where[j] = f"tick {r.tick} {core.mode.value}"
            out.ticks += 1
        supervisor = core.supervisor_state
        for js in supervisor.reach.joints:
            if not math.isnan(js.anchor_rad) and js.frozen_ticks > 0:
                out.closest_rad = max(out.closest_rad, js.d_lo_rad, -js.d_hi_rad)
        commanding = supervisor.reach.commanding and (core.mode in ENABLED_MODES or core.holding)
        previous[:] = [
            _Period(state, supervisor.last_torque_nm, supervisor.reach.torque_before_nm, commanding)
        ]

    rig.on_tick = on_tick


def measure(
    config: str, controller: str, seconds: float, check: bool, estop_s: float | None = None
) -> Residual:
    """One lockstep run of ``config`` with ``controller`` for ``seconds`` (simulated); with
    ``estop_s``, an operator estop that long after the start (the safe stop then runs: a hold
    on configs whose trusted faults hold)."""
    overrides: dict[str, object] = {"scenario": {"controller": controller}}
    if not check:
        overrides["safety"] = {"model_acceleration_error_rad_s2": [UNBOUNDED_RAD_S2] * 2}
    out = Residual([0.0, 0.0], ["-", "-"])
    with scratch_folder() as folder:
        rig = build_rig(config, overrides, Path(folder))
        try:
            _watch(rig, out)
            core = rig.daemon.core
            rate = core.daemon.rate_hz
            total = round(seconds * rate)
            if estop_s is not None:
                rig.run(round(estop_s * rate))
                rig.daemon.loop.request(Event.ESTOP)
                total -= round(estop_s * rate)
            rig.run(total)
            out.faults = ",".join(
                f"{f.kind.value}@{f.tick}" + ("!" if f.kind in FEEDBACK_FAULTS else "")
                for f in core.faults
            )
            if core.mode is not Mode.ARMED and not out.faults:
                out.faults = core.mode.value
        finally:
            rig.close()
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: one line per (config, controller)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--check", action="store_true", help="keep the configured b")
    parser.add_argument("--estop-s", type=float, default=None, help="estop after this long")
    args = parser.parse_args(argv)
    for config in args.configs.split(","):
        for controller in args.controllers.split(","):
            r = measure(config, controller, args.seconds, args.check, args.estop_s)
            sys.stdout.write(
                f"{config:24} {controller:8} excess {r.excess_rad_s2[0]:7.3f} "
                f"({r.where[0]}) {r.excess_rad_s2[1]:7.3f} ({r.where[1]}) rad/s²; "
                f"closest {r.closest_rad * 1e3:.3f} mrad; {r.ticks} ticks; "
                f"faults {r.faults or '-'}\n"
            )
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
