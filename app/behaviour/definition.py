"""Declarative behaviour-network definitions and their validation.

A network is data: a set of environment propositions, the goal proposition(s), and
behaviours, each with a precondition list, an add list, a delete list and an action
(a pure function from a :class:`~app.core.percept.Percept` to a
:class:`~app.core.percept.MotorCommand`).  :class:`NetworkDefinition` validates itself
on construction and raises :class:`NetworkDefinitionError`, whose message names the
network, the behaviour and the field at fault.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from app.core.percept import MotorCommand, Percept

Action = Callable[[Percept], MotorCommand]
"""A motor rule: sensor readings in, wheel speeds and gripper command out.  Must be pure."""


class BehaviourRole(StrEnum):
    """How the module controller treats a behaviour once its network has chosen it.

    The role never influences which behaviour the engine selects; it only tells the
    controller what the choice means (see ``docs/BEHAVIOUR.md``).
    """

    ACT = "act"
    """An ordinary behaviour: when its network chooses it, its action drives the robot."""
    EXPLORE = "explore"
    """A blind search (e.g. turning on the spot); the common navigate module may act instead."""
    WAIT = "wait"
    """Holds still in front of a closed door; its module reports ``BLOCKED`` while chosen."""


def _stop(_: Percept) -> MotorCommand:
    return MotorCommand.stop()


@dataclass(frozen=True, slots=True)
class Behaviour:
    """One behaviour of a network.

    ``preconditions`` must all be true for the behaviour to be *executable*.
    ``add_list`` holds what is likely true after it runs, ``delete_list`` what is
    likely false.  Lists are stored as tuples in the order given.  A behaviour with
    no preconditions is always executable, which is rarely intended, so it is
    rejected unless ``allow_empty_preconditions`` is set.
    """

    name: str
    preconditions: tuple[str, ...]
    add_list: tuple[str, ...] = ()
    delete_list: tuple[str, ...] = ()
    action: Action = _stop
    role: BehaviourRole = BehaviourRole.ACT
    allow_empty_preconditions: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        # Accept any iterable (lists read naturally in definitions) but store tuples, so
        # a definition is hashable and cannot change after validation.
        object.__setattr__(self, "preconditions", tuple(self.preconditions))
        object.__setattr__(self, "add_list", tuple(self.add_list))
        object.__setattr__(self, "delete_list", tuple(self.delete_list))


class NetworkDefinitionError(ValueError):
    """A network definition is invalid.

    ``network``, ``behaviour`` and ``field`` locate the fault (the latter two are
    ``None`` when the fault is not in one behaviour or field); the message repeats them.
    """

    def __init__(
        self,
        network: str,
        problem: str,
        *,
        behaviour: str | None = None,
        field: str | None = None,
    ) -> None:
        where = f"network {network!r}"
        if behaviour is not None:
            where += f", behaviour {behaviour!r}"
        if field is not None:
            where += f", field {field!r}"
        super().__init__(f"{where}: {problem}")
        self.network = network
        self.behaviour = behaviour
        self.field = field
        self.problem = problem


def _duplicates(names: Iterable[str]) -> list[str]:
    seen: set[str] = set()
    repeated: list[str] = []
    for name in names:
        if name in seen and name not in repeated:
            repeated.append(name)
        seen.add(name)
    return repeated


@dataclass(frozen=True, slots=True)
class NetworkDefinition:
    """A whole network: propositions, goals and behaviours, validated on construction.

    Rules (each violation raises :class:`NetworkDefinitionError`):

    * ``name`` and every proposition and behaviour name are non-empty;
    * propositions are unique; behaviour names are unique;
    * there is at least one goal and one behaviour; goals are known, unique propositions;
    * every entry of every precondition, add and delete list is a known proposition,
      with no repeats inside one list;
    * preconditions are non-empty unless the behaviour allows it explicitly;
    * no proposition is both in a behaviour's add list and its delete list.
    """

    name: str
    propositions: tuple[str, ...]
    goals: tuple[str, ...]
    behaviours: tuple[Behaviour, ...]
    description: str = ""
    _known: frozenset[str] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "propositions", tuple(self.propositions))
        object.__setattr__(self, "_known", frozenset(self.propositions))
        object.__setattr__(self, "goals", tuple(self.goals))
        object.__setattr__(self, "behaviours", tuple(self.behaviours))
        self._validate()

    @property
    def behaviour_names(self) -> tuple[str, ...]:
        """Behaviour names in definition order (the engine's index order)."""
        return tuple(b.name for b in self.behaviours)

    def behaviour(self, name: str) -> Behaviour:
        """The behaviour called ``name``; ``KeyError`` if there is none."""
        for candidate in self.behaviours:
            if candidate.name == name:
                return candidate
        raise KeyError(f"network {self.name!r} has no behaviour {name!r}")

    def true_propositions(self, state: Mapping[str, bool]) -> tuple[str, ...]:
        """The propositions ``state`` marks true, in definition order.

        ``state`` maps proposition names to truth; a proposition it leaves out is false.
        A name that is not a proposition of the network raises ``ValueError``, because
        it is almost always a misspelling that would otherwise silently read as false.
        """
        for name in state:
            if name not in self._known:
                raise ValueError(
                    f"network {self.name!r}: the state names unknown proposition {name!r}"
                )
        return tuple(p for p in self.propositions if state.get(p, False))

    def _fail(self, problem: str, behaviour: str | None = None, field: str | None = None) -> None:
        raise NetworkDefinitionError(
            self.name or "<unnamed>", problem, behaviour=behaviour, field=field
        )

    def _validate(self) -> None:
        if not self.name:
            self._fail("the network needs a name", field="name")
        for proposition in self.propositions:
            if not proposition:
                self._fail("a proposition name is empty", field="propositions")
        for repeated in _duplicates(self.propositions):
            self._fail(f"proposition {repeated!r} is listed twice", field="propositions")
        known = set(self.propositions)

        if not self.goals:
            self._fail("a network needs at least one goal", field="goals")
        for goal in self.goals:
            if goal not in known:
                self._fail(f"goal {goal!r} is not a proposition of the network", field="goals")
        for repeated in _duplicates(self.goals):
            self._fail(f"goal {repeated!r} is listed twice", field="goals")

        if not self.behaviours:
            self._fail("a network needs at least one behaviour", field="behaviours")
        for behaviour in self.behaviours:
            if not behaviour.name:
                self._fail("a behaviour has an empty name", field="name")
        for repeated in _duplicates(self.behaviour_names):
            self._fail(
                "the name is used by more than one behaviour", behaviour=repeated, field="name"
            )

        for behaviour in self.behaviours:
            self._validate_behaviour(behaviour, known)

    def _validate_behaviour(self, behaviour: Behaviour, known: set[str]) -> None:
        lists = (
            ("preconditions", behaviour.preconditions),
            ("add_list", behaviour.add_list),
            ("delete_list", behaviour.delete_list),
        )
        for field_name, entries in lists:
            for entry in entries:
                if entry not in known:
                    self._fail(f"unknown proposition {entry!r}", behaviour.name, field_name)
            for repeated in _duplicates(entries):
                self._fail(f"proposition {repeated!r} is listed twice", behaviour.name, field_name)
        if not behaviour.preconditions and not behaviour.allow_empty_preconditions:
            self._fail(
                "preconditions are empty (the behaviour would always be executable); "
                "set allow_empty_preconditions=True if that is intended",
                behaviour.name,
                "preconditions",
            )
        both = [p for p in behaviour.add_list if p in behaviour.delete_list]
        if both:
            self._fail(
                f"{both[0]!r} is in both the add list and the delete list",
                behaviour.name,
                "delete_list",
            )
        if not callable(behaviour.action):
            self._fail("the action is not callable", behaviour.name, "action")
