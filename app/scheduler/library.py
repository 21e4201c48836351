"""The basic behaviour library: parse, validate and expand command definitions.

A definition is JSON (stored per version in ``library_entries``): subtasks, each a name
and its modules in order, each module a catalogue name and its parameters::

    {"subtasks": [{"name": "pick_up",
                   "modules": [{"module": <ModuleName.NAVIGATE>, "params": {}},
                               {"module": <ModuleName.GO_TO_ROOM>, "params": {"room": "$from"}},
                               {"module": <ModuleName.FIND_OBJECT>, "params": {}}]},
                  …]}

(the start of the default *deliver* of :mod:`app.core.default_library`; in the JSON a
module is named by its :class:`~app.core.modules.ModuleName` value).

Parameters starting with ``$`` are filled from the task: ``$from`` (departure room) and
``$to`` (destination).  Expanding a definition for a task gives its :class:`Plan`.
The modules a definition may use and their parameters are those of the catalogue
(:data:`app.core.modules.CATALOGUE`).

Pure: no I/O; invalid input raises :class:`ValidationFailed` naming the field.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from app.core.modules import CATALOGUE, PLANNABLE
from app.scheduler.errors import ValidationFailed
from app.scheduler.model import (
    GRIP_DELTA,
    ModuleCall,
    Plan,
    Subtask,
    fits_gripper,
    is_finished,
    load_after,
    next_room,
    next_subtask,
    peak_load,
    safe_checkpoint,
    skip_count,
    subtask_room,
)

MODULE_PARAMS: Mapping[str, tuple[str, ...]] = {
    name.value: CATALOGUE[name].params for name in PLANNABLE
}
"""The modules a definition may use, with the parameters each requires (and accepts),
from the catalogue (:data:`app.core.modules.CATALOGUE`)."""

PLACEHOLDERS: Mapping[str, str] = {"$from": "from_room", "$to": "to_room"}
"""Placeholder → the task field it is filled from."""

COMMAND_PATTERN = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
"""A command type's name: lower case, digits and underscores, at most 32 characters."""

MAX_SUBTASKS = 16
MAX_MODULES_PER_SUBTASK = 16
MAX_NAME_LENGTH = 32


def validate_command_name(command: str, *, field: str = "command") -> str:
    """Return ``command`` if it is a well-formed command name, else raise."""
    if not isinstance(command, str) or not COMMAND_PATTERN.fullmatch(command):
        raise ValidationFailed(
            "must be 1-32 characters: a lower-case letter, then letters, digits or '_'",
            field=field,
        )
    return command


def parse_definition(
    raw: Any, rooms: Collection[str], *, field: str = "definition"
) -> tuple[Subtask, ...]:
    """Validate a raw definition and return its subtasks (placeholders left in).

    Rules: 1..16 subtasks, each with a name and 1..16 modules; every module is one of
    :data:`MODULE_PARAMS` with exactly its parameters; a room is a known room or a
    placeholder; the gripper is used sensibly (``find_object`` only with empty hands,
    ``release_object`` only when holding, and nothing held at the end).
    """
    if not isinstance(raw, Mapping) or set(raw) != {"subtasks"}:
        raise ValidationFailed("must be an object with exactly one key, 'subtasks'", field=field)
    subtasks_raw = raw["subtasks"]
    if not isinstance(subtasks_raw, list) or not 1 <= len(subtasks_raw) <= MAX_SUBTASKS:
        raise ValidationFailed(
            f"must be a list of 1..{MAX_SUBTASKS} subtasks", field=f"{field}.subtasks"
        )
    subtasks: list[Subtask] = []
    names: set[str] = set()
    holding = 0
    for s_index, s_raw in enumerate(subtasks_raw):
        s_field = f"{field}.subtasks[{s_index}]"
        if not isinstance(s_raw, Mapping) or set(s_raw) != {"name", "modules"}:
            raise ValidationFailed("must be an object with 'name' and 'modules'", field=s_field)
        name = s_raw["name"]
        if not isinstance(name, str) or not 1 <= len(name) <= MAX_NAME_LENGTH:
            raise ValidationFailed(
                f"must be a string of 1..{MAX_NAME_LENGTH} characters", field=f"{s_field}.name"
            )
        if name in names:
            raise ValidationFailed(f"duplicate subtask name {name!r}", field=f"{s_field}.name")
        names.add(name)
        modules_raw = s_raw["modules"]
        if (
            not isinstance(modules_raw, list)
            or not 1 <= len(modules_raw) <= MAX_MODULES_PER_SUBTASK
        ):
            raise ValidationFailed(
                f"must be a list of 1..{MAX_MODULES_PER_SUBTASK} modules",
                field=f"{s_field}.modules",
            )
        calls: list[ModuleCall] = []
        for m_index, m_raw in enumerate(modules_raw):
            call = _parse_call(m_raw, rooms, field=f"{s_field}.modules[{m_index}]")
            holding += GRIP_DELTA.get(call.module, 0)
            if holding < 0:
                raise ValidationFailed(
                    "release_object with nothing held", field=f"{s_field}.modules[{m_index}]"
                )
            if holding > 1:
                raise ValidationFailed(
                    "find_object while already holding this task's object",
                    field=f"{s_field}.modules[{m_index}]",
                )
            calls.append(call)
        subtasks.append(Subtask(name=name, modules=tuple(calls)))
    if holding != 0:
        raise ValidationFailed("the object picked up is never released", field=f"{field}.subtasks")
    return tuple(subtasks)


def _parse_call(raw: Any, rooms: Collection[str], *, field: str) -> ModuleCall:
    if not isinstance(raw, Mapping) or not {"module"} <= set(raw) <= {"module", "params"}:
        raise ValidationFailed("must be an object with 'module' and optional 'params'", field=field)
    module = raw["module"]
    if module not in MODULE_PARAMS:
        raise ValidationFailed(
            f"unknown module {module!r}; known: {', '.join(sorted(MODULE_PARAMS))}",
            field=f"{field}.module",
        )
    params = raw.get("params", {})
    if not isinstance(params, Mapping):
        raise ValidationFailed("must be an object", field=f"{field}.params")
    wanted = set(MODULE_PARAMS[module])
    if set(params) != wanted:
        need = ", ".join(sorted(wanted)) or "no parameters"
        raise ValidationFailed(f"{module} takes {need}", field=f"{field}.params")
    for key, value in params.items():
        if not isinstance(value, str) or (value not in PLACEHOLDERS and value not in rooms):
            valid = ", ".join([*PLACEHOLDERS, *sorted(rooms)])
            raise ValidationFailed(
                f"unknown room {value!r}; valid: {valid}", field=f"{field}.params.{key}"
            )
    return ModuleCall(module=module, params=dict(params))


def required_fields(subtasks: Sequence[Subtask]) -> frozenset[str]:
    """The task fields (``from_room``, ``to_room``) a definition's placeholders need."""
    return frozenset(
        PLACEHOLDERS[v]
        for s in subtasks
        for m in s.modules
        for v in m.params.values()
        if v in PLACEHOLDERS
    )


def expand(
    command: str,
    version: int,
    subtasks: Sequence[Subtask],
    *,
    from_room: str | None,
    to_room: str,
) -> Plan:
    """Fill the placeholders from the task: the task's plan.

    Raises :class:`ValidationFailed` (field ``from_room``) when the definition needs a
    departure room and the task has none.
    """
    values = {"$from": from_room, "$to": to_room}
    resolved: list[Subtask] = []
    for s in subtasks:
        calls: list[ModuleCall] = []
        for m in s.modules:
            params: dict[str, str] = {}
            for key, value in m.params.items():
                if value in PLACEHOLDERS:
                    filled = values[value]
                    if filled is None:
                        raise ValidationFailed(
                            f"required: command {command!r} starts in the departure room",
                            field=PLACEHOLDERS[value],
                        )
                    params[key] = filled
                else:
                    params[key] = value
            calls.append(ModuleCall(m.module, params))
        resolved.append(Subtask(s.name, tuple(calls)))
    return Plan(command=command, version=version, subtasks=tuple(resolved))


__all__ = [
    "COMMAND_PATTERN",
    "GRIP_DELTA",
    "MAX_MODULES_PER_SUBTASK",
    "MAX_NAME_LENGTH",
    "MAX_SUBTASKS",
    "MODULE_PARAMS",
    "PLACEHOLDERS",
    "expand",
    "fits_gripper",
    "is_finished",
    "load_after",
    "next_room",
    "next_subtask",
    "parse_definition",
    "peak_load",
    "required_fields",
    "safe_checkpoint",
    "skip_count",
    "subtask_room",
    "validate_command_name",
]
