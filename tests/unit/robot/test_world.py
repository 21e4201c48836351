from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from app.robot import World, WorldError, load_world, parse_world, world_data


def test_office_has_four_coloured_rooms_each_with_one_door(office: World) -> None:
    assert office.rooms == ("room1", "room2", "room3", "room4")
    assert [office.door_colour(r) for r in office.rooms] == ["red", "green", "blue", "yellow"]
    assert office.colour_to_room() == {
        "red": "room1",
        "green": "room2",
        "blue": "room3",
        "yellow": "room4",
    }
    assert all(d.width == 160.0 for d in office.doors)
    corridor = office.region("corridor").rect
    assert corridor[3] - corridor[1] == 300.0
    assert 1400.0 <= corridor[2] - corridor[0] <= 1800.0


def test_every_room_has_a_start_inside_it_and_lights_sit_on_objects(office: World) -> None:
    for room in office.rooms:
        start = office.start(room)
        assert office.region_at(start.x, start.y) == room
    assert office.region_at(office.start("corridor").x, office.start("corridor").y) == "corridor"
    assert [lt.at for lt in office.lights] == [o.at for o in office.objects]


def _mutate(change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    data = world_data()
    change(data)
    return data


def _move_door_off_wall(d: dict[str, Any]) -> None:
    d["doors"][2]["from"] = [520, 450]
    d["doors"][2]["to"] = [680, 450]


def _second_door(d: dict[str, Any]) -> None:
    d["doors"].append(dict(d["doors"][0], colour="magenta"))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda d: d["regions"][2]["rect"].__setitem__(0, 700),
            "regions[2] 'room2': overlaps regions[1] 'room1'",
        ),
        (_move_door_off_wall, "doors[2] 'room3': not on any wall"),
        (
            lambda d: d["doors"][1].__setitem__("colour", "purple"),
            "doors[1] 'room2': unknown colour 'purple'",
        ),
        (lambda d: d["doors"].pop(3), "regions 'room4': room has no door"),
        (_second_door, "doors[4] 'room1': second door for 'room1'"),
        (lambda d: d["doors"][0].pop("to"), "doors[0] 'room1': missing field 'to'"),
        (lambda d: d.pop("walls"), "world: missing field 'walls'"),
        (
            lambda d: d["doors"][3].__setitem__("colour", "red"),
            "doors[3] 'room4': colour 'red' already used by doors[0]",
        ),
        (
            lambda d: d["starts"]["room1"].__setitem__("at", [160, 1000]),
            "starts 'room1': the robot would overlap walls[8]",
        ),
        (lambda d: d["starts"].pop("room2"), "starts: missing start 'room2'"),
        (
            lambda d: d["lights"][0].__setitem__("at", [900, 1000]),
            "lights[0] 'room1': (900.0, 1000.0) is not inside 'room1'",
        ),
        (
            lambda d: d["regions"][1].__setitem__("display_name", 7),
            "regions[1] 'room1': display_name must be text",
        ),
        (
            lambda d: d["regions"][1].__setitem__("display_name", "x" * 41),
            "regions[1] 'room1': display_name must be text of at most 40",
        ),
    ],
)
def test_a_bad_world_gives_one_error_naming_the_problem_and_where(
    change: Callable[[dict[str, Any]], None], message: str
) -> None:
    with pytest.raises(WorldError) as info:
        parse_world(_mutate(change), source="office.json")
    assert str(info.value).startswith(f"office.json: {message}")


def test_a_file_that_is_not_json_is_a_world_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text("{ not json", encoding="utf-8")
    with pytest.raises(WorldError, match=r"^broken\.json: not valid JSON"):
        load_world(path)


def test_a_world_file_on_disk_loads_like_the_packaged_one(tmp_path: Path, office: World) -> None:
    path = tmp_path / "copy.json"
    path.write_text(json.dumps(world_data()), encoding="utf-8")
    assert load_world(path) == office


def test_rooms_have_display_names_or_their_ids(office: World) -> None:
    names = office.display_names()
    assert names["room1"] == "Mail room" and names["corridor"] == "Corridor"
    data = _mutate(lambda d: d["regions"][1].pop("display_name"))
    assert parse_world(data, source="office.json").display_names()["room1"] == "room1"
