"""The basic behaviour library's default entries, as the code knows them.

Two commands (SPEC §3): ``deliver`` (subtask ``pick_up``: navigate, go to room(from), find
object; subtask ``drop_off``: navigate, go to room(to), release) and ``go`` (navigate, go to
room(to)).  Definitions are the library's JSON shape (see :mod:`app.scheduler.library`);
a parameter :data:`FROM_ROOM` or :data:`TO_ROOM` is filled from the task.

Migration 0001 seeds the database with a frozen copy of this data (a migration must not
import code that may change); a test keeps the two equal.  The code reads it from here:
the robot's stand-alone runs (:func:`app.robot.driver.delivery_calls`) run exactly the
sequence a fresh service plans.

Pure data: no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from app.core.modules import ModuleName

FROM_ROOM = "$from"
"""Placeholder for the task's departure room."""
TO_ROOM = "$to"
"""Placeholder for the task's destination room."""


def _call(module: ModuleName, **params: str) -> dict[str, Any]:
    return {"module": module.value, "params": params}


DEFAULT_LIBRARY: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "deliver": {
            "subtasks": [
                {
                    "name": "pick_up",
                    "modules": [
                        _call(ModuleName.NAVIGATE),
                        _call(ModuleName.GO_TO_ROOM, room=FROM_ROOM),
                        _call(ModuleName.FIND_OBJECT),
                    ],
                },
                {
                    "name": "drop_off",
                    "modules": [
                        _call(ModuleName.NAVIGATE),
                        _call(ModuleName.GO_TO_ROOM, room=TO_ROOM),
                        _call(ModuleName.RELEASE_OBJECT),
                    ],
                },
            ]
        },
        "go": {
            "subtasks": [
                {
                    "name": "go",
                    "modules": [
                        _call(ModuleName.NAVIGATE),
                        _call(ModuleName.GO_TO_ROOM, room=TO_ROOM),
                    ],
                }
            ]
        },
    }
)
"""Command → definition (version 1 of each entry)."""
