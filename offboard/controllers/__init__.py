"""The paper's controllers: IBS (eqs 9-40) and IBS-CF (eqs 41-54)."""

from offboard.controllers.common import ControllerParams, ControlOutput, VehicleState
from offboard.controllers.ibs import IBSController
from offboard.controllers.ibs_cf import IBSCFController
from quadcore.airframe import VehicleParams
from quadcore.config import load_config

CONTROLLERS = {"ibs": IBSController, "ibs_cf": IBSCFController}


def make_controller(vehicle: VehicleParams, params: ControllerParams):
    """The controller named by ``params.kind``, built on the nominal ``vehicle``."""
    return CONTROLLERS[params.kind](vehicle, params)


def load_controller_params(path: str) -> ControllerParams:
    return load_config(path, ControllerParams)


__all__ = [
    "CONTROLLERS",
    "ControlOutput",
    "ControllerParams",
    "IBSCFController",
    "IBSController",
    "VehicleState",
    "load_controller_params",
    "make_controller",
]
