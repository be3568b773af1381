"""The controllers: the paper's IBS (eqs 9-40) and IBS-CF (eqs 41-54), the SE(3)
geometric controller and the PX4-style cascade, all behind one protocol
(offboard/controllers/protocol.py), found by name (offboard/controllers/registry.py)."""

from offboard.controllers.common import ControllerParams, ControlOutput, VehicleState
from offboard.controllers.ibs import IBSController
from offboard.controllers.ibs_cf import IBSCFController
from offboard.controllers.protocol import OUTPUT_LEVELS, Controller
from offboard.controllers.registry import (
    BUILTINS,
    ControllerError,
    controller_class_for,
    find_controller,
    load_controller_params,
    load_params,
    make_controller,
)

__all__ = [
    "BUILTINS",
    "OUTPUT_LEVELS",
    "ControlOutput",
    "Controller",
    "ControllerError",
    "ControllerParams",
    "IBSCFController",
    "IBSController",
    "VehicleState",
    "controller_class_for",
    "find_controller",
    "load_controller_params",
    "load_params",
    "make_controller",
]
