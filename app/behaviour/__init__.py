"""The reactive level: Maes-style behaviour networks and the paper's four modules.

Pure code: no clock, no I/O, no physics; percepts and commands come from
:mod:`app.core.percept`, module names from :mod:`app.core.modules`.  The robot worker
needs only::

    from app.behaviour import create_controller
    controller = create_controller(ModuleName.GO_TO_ROOM, room="room1", door_colours=doors)
    controller.reset()
    step = controller.step(percept)   # -> ControlStep(command, status, module, behaviour, ...)
"""

from __future__ import annotations

from app.behaviour.config import EngineConfig, Variant
from app.behaviour.controller import ControlStep, ModuleController
from app.behaviour.definition import (
    Behaviour,
    BehaviourRole,
    NetworkDefinition,
    NetworkDefinitionError,
)
from app.behaviour.engine import BehaviourNetwork
from app.behaviour.module import BehaviourModule, ModuleStatus, ModuleStep
from app.behaviour.reference import ReferenceNetwork
from app.behaviour.registry import (
    MODULE_NAMES,
    UnknownModuleError,
    create_controller,
    create_module,
)
from app.behaviour.trace import StepTrace

__all__ = [
    "MODULE_NAMES",
    "Behaviour",
    "BehaviourModule",
    "BehaviourNetwork",
    "BehaviourRole",
    "ControlStep",
    "EngineConfig",
    "ModuleController",
    "ModuleStatus",
    "ModuleStep",
    "NetworkDefinition",
    "NetworkDefinitionError",
    "ReferenceNetwork",
    "StepTrace",
    "UnknownModuleError",
    "Variant",
    "create_controller",
    "create_module",
]
