"""The basic behaviour library: validation messages, expansion, plan reading."""

from __future__ import annotations

import pytest

from app.scheduler.errors import ValidationFailed
from app.scheduler.estimates import TravelCosts, observe
from app.scheduler.library import (
    expand,
    load_after,
    next_room,
    parse_definition,
    required_fields,
    safe_checkpoint,
    skip_count,
)
from app.scheduler.model import Plan
from tests.unit.scheduler.support import default_library

ROOMS = {"room1", "room2", "room3", "room4", "corridor"}


def deliver(src: str | None, dst: str) -> Plan:
    subtasks = parse_definition(default_library()["deliver"], ROOMS)
    return expand("deliver", 1, subtasks, from_room=src, to_room=dst)


def test_seeded_deliver_expands_to_the_papers_two_subtasks() -> None:
    p = deliver("room2", "room1")
    assert [(m.module, dict(m.params)) for m in p.subtasks[0].modules] == [
        ("navigate", {}),
        ("go_to_room", {"room": "room2"}),
        ("find_object", {}),
    ]
    assert next_room(p, -1) == "room2" and next_room(p, 0) == "room1" and next_room(p, 1) is None
    assert [load_after(p, c) for c in (-1, 0, 1)] == [0, 1, 0]
    assert safe_checkpoint(p, 0) == -1
    assert Plan.from_json(p.to_json()) == p
    assert required_fields(parse_definition(default_library()["deliver"], ROOMS)) == {
        "from_room",
        "to_room",
    }


def test_skip_leading_moves_to_the_room_the_robot_is_in() -> None:
    p = deliver("room2", "room1")
    assert skip_count(p.subtasks[0], "room2") == 2
    assert skip_count(p.subtasks[0], "room3") == 0
    assert skip_count(p.subtasks[0], None) == 0


@pytest.mark.parametrize(
    ("definition", "field", "words"),
    [
        ({"steps": []}, "definition", "subtasks"),
        ({"subtasks": []}, "definition.subtasks", "1..16"),
        (
            {"subtasks": [{"name": "a", "modules": [{"module": "go_to_room", "params": {}}]}]},
            "definition.subtasks[0].modules[0].params",
            "room",
        ),
        (
            {
                "subtasks": [
                    {
                        "name": "a",
                        "modules": [{"module": "go_to_room", "params": {"room": "attic"}}],
                    }
                ]
            },
            "definition.subtasks[0].modules[0].params.room",
            "valid: $from, $to, corridor",
        ),
        (
            {"subtasks": [{"name": "a", "modules": [{"module": "release_object"}]}]},
            "definition.subtasks[0].modules[0]",
            "nothing held",
        ),
        (
            {"subtasks": [{"name": "a", "modules": [{"module": "find_object"}]}]},
            "definition.subtasks",
            "never released",
        ),
    ],
)
def test_invalid_definitions_name_the_field(definition: object, field: str, words: str) -> None:
    with pytest.raises(ValidationFailed) as caught:
        parse_definition(definition, ROOMS)
    assert caught.value.field == field and words in caught.value.message


def test_running_mean_and_prior_blend() -> None:
    stat = observe(observe(None, 100), 200)
    assert (stat.mean_steps, stat.samples) == (150.0, 2)
    p = deliver("room2", "room1")
    go = p.subtasks[0].modules[1]
    # prior 180, two samples at mean 150: (180 + 2·150)/3 = 160
    assert TravelCosts({("corridor", "room2"): stat}).estimate(go, "corridor") == 160.0
    assert TravelCosts().remaining_steps(p, -1, 0, "corridor") == 60 + 180 + 90 + 60 + 180 + 15
    # from room2 the first two modules are skipped
    assert TravelCosts().remaining_steps(p, -1, 0, "room2") == 90 + 60 + 180 + 15
