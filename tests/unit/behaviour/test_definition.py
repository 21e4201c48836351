"""Invalid network definitions are rejected with a message naming behaviour and field."""

from __future__ import annotations

import pytest

from app.behaviour.definition import Behaviour, NetworkDefinition, NetworkDefinitionError


def _network(*behaviours: Behaviour, goals: tuple[str, ...] = ("g",)) -> NetworkDefinition:
    return NetworkDefinition("net", ("a", "b", "g"), goals, behaviours)


def test_unknown_proposition_names_the_behaviour_and_the_field() -> None:
    with pytest.raises(NetworkDefinitionError) as caught:
        _network(Behaviour("fetch", ("a",), ("door_near",)))
    error = caught.value
    assert (error.network, error.behaviour, error.field) == ("net", "fetch", "add_list")
    assert (
        str(error)
        == "network 'net', behaviour 'fetch', field 'add_list': unknown proposition 'door_near'"
    )


def test_duplicate_behaviour_names_are_rejected() -> None:
    with pytest.raises(NetworkDefinitionError, match="behaviour 'fetch', field 'name'"):
        _network(Behaviour("fetch", ("a",)), Behaviour("fetch", ("b",)))


def test_empty_preconditions_need_an_explicit_permission() -> None:
    with pytest.raises(NetworkDefinitionError, match="behaviour 'idle', field 'preconditions'"):
        _network(Behaviour("idle", ()))
    allowed = _network(Behaviour("idle", (), allow_empty_preconditions=True))
    assert allowed.behaviour_names == ("idle",)


def test_a_proposition_cannot_be_both_added_and_deleted() -> None:
    with pytest.raises(
        NetworkDefinitionError, match="'b' is in both the add list and the delete list"
    ):
        _network(Behaviour("flip", ("a",), ("b",), ("b",)))


def test_goals_must_be_known_and_present() -> None:
    with pytest.raises(
        NetworkDefinitionError, match="field 'goals': goal 'h' is not a proposition"
    ):
        _network(Behaviour("x", ("a",)), goals=("h",))
    with pytest.raises(NetworkDefinitionError, match="at least one goal"):
        _network(Behaviour("x", ("a",)), goals=())


def test_repeats_inside_a_list_and_duplicate_propositions_are_rejected() -> None:
    with pytest.raises(
        NetworkDefinitionError, match="field 'preconditions': proposition 'a' is listed twice"
    ):
        _network(Behaviour("x", ("a", "a")))
    with pytest.raises(NetworkDefinitionError, match="proposition 'a' is listed twice"):
        NetworkDefinition("net", ("a", "a", "g"), ("g",), (Behaviour("x", ("a",)),))


def test_lists_given_as_lists_are_stored_as_tuples() -> None:
    network = _network(Behaviour("x", ["a"], ["g"], ["b"]))  # type: ignore[arg-type]
    assert network.behaviours[0].preconditions == ("a",)
    assert network.behaviours[0].add_list == ("g",)


def test_a_state_naming_an_unknown_proposition_is_refused() -> None:
    network = _network(Behaviour("x", ("a",)))
    assert network.true_propositions({"a": True, "b": False}) == ("a",)
    with pytest.raises(ValueError, match="unknown proposition 'door'"):
        network.true_propositions({"door": True})
