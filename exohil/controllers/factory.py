"""Build a controller by name from its parameters (the composition root calls this)."""

from typing import Final

from exohil.arm_model import ArmCoefficients
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.base import Controller
from exohil.controllers.baselines import ComputedTorquePd, GravityCompensation
from exohil.controllers.mobayen import Mobayen
from exohil.controllers.params import ControllersParams
from exohil.controllers.rntsmc import Rntsmc
from exohil.controllers.transparent import AssistAsNeeded, Transparent
from exohil.errors import ConfigError

CONTROLLER_NAMES: Final = (
    "antsmc",
    "rntsmc",
    "mobayen",
    "ctc",
    "gravity",
    "transparent",
    "assist",
)


def build_controller(name: str, arm: ArmCoefficients, params: ControllersParams) -> Controller:
    """Return the controller ``name`` compiled for the nominal arm ``arm``.

    Raises:
        ConfigError: ``name`` is not one of :data:`CONTROLLER_NAMES`.
    """
    if name == "antsmc":
        return Antsmc.create(arm, params.antsmc)
    if name == "rntsmc":
        return Rntsmc.create(arm, params.rntsmc)
    if name == "mobayen":
        return Mobayen.create(arm, params.mobayen)
    if name == "ctc":
        return ComputedTorquePd(arm, params.ctc)
    if name == "gravity":
        return GravityCompensation(arm, params.gravity)
    if name == "transparent":
        return Transparent(arm, params.transparent)
    if name == "assist":
        antsmc = Antsmc.create(arm, params.antsmc)
        return AssistAsNeeded.create(arm, params.transparent, antsmc, params.assist)
    raise ConfigError(
        "controller", f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})"
    )
