"""The vectorised engine agrees with the reference on random networks and states."""

from __future__ import annotations

from dataclasses import dataclass, replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.behaviour.config import EngineConfig, Variant
from app.behaviour.definition import Behaviour, NetworkDefinition
from app.behaviour.engine import BehaviourNetwork
from app.behaviour.reference import ReferenceNetwork


@dataclass(frozen=True)
class Case:
    definition: NetworkDefinition
    config: EngineConfig
    states: list[dict[str, bool]]


@st.composite
def cases(draw: st.DrawFn) -> Case:
    n_props = draw(st.integers(2, 8))
    props = tuple(f"p{n}" for n in range(n_props))
    n_behaviours = draw(st.integers(1, 8))
    behaviours = []
    for b in range(n_behaviours):
        pre = draw(st.sets(st.sampled_from(props), min_size=1, max_size=3))
        add = draw(st.sets(st.sampled_from(props), max_size=3))
        delete = draw(st.sets(st.sampled_from(props), max_size=2)) - add
        behaviours.append(
            Behaviour(f"b{b}", tuple(sorted(pre)), tuple(sorted(add)), tuple(sorted(delete)))
        )
    goals = tuple(sorted(draw(st.sets(st.sampled_from(props), min_size=1, max_size=2))))
    definition = NetworkDefinition("random", props, goals, tuple(behaviours))
    weight = st.floats(0.0, 2.0, allow_nan=False)
    variant = draw(st.sampled_from(Variant))
    config = EngineConfig(
        variant=variant,
        w_e=draw(weight),
        w_g=draw(weight),
        w_p=draw(weight),
        w_s=draw(weight),
        w_c=draw(weight),
        rounds=draw(st.integers(0, 4)),
        theta=draw(st.floats(0.1, 60.0)),
        decay=draw(st.floats(0.0, 1.0)),
        activation_max=draw(st.floats(1.0, 100.0)),
        phi=draw(st.floats(0.0, 40.0)),
        gamma=draw(st.floats(1.0, 100.0)),
        delta=draw(st.floats(0.0, 80.0)),
        pi=draw(st.floats(1.0, 40.0)),
    )
    state = st.fixed_dictionaries({p: st.booleans() for p in props})
    states = draw(st.lists(state, min_size=1, max_size=4))
    return Case(definition, config, states)


@settings(max_examples=300, deadline=None)
@given(cases())
def test_reference_and_vectorised_engines_agree(case: Case) -> None:
    reference = ReferenceNetwork(case.definition, case.config)
    vectorised = BehaviourNetwork(case.definition, case.config, vectorised=True)
    for state in case.states:
        expected = reference.step(state)
        actual = vectorised.step(state)
        assert actual.chosen == expected.chosen
        assert actual.executable == expected.executable
        assert actual.theta_lowerings == expected.theta_lowerings
        assert actual.theta == pytest.approx(expected.theta, abs=1e-12)
        assert list(actual.activations) == list(expected.activations)
        for name, value in expected.activations.items():
            assert actual.activations[name] == pytest.approx(value, abs=1e-9, rel=0.0)


@settings(max_examples=300, deadline=None)
@given(cases())
def test_the_list_path_equals_the_reference_bit_for_bit(case: Case) -> None:
    config = replace(case.config, variant=Variant.WEIGHTED)
    reference = ReferenceNetwork(case.definition, config)
    lists = BehaviourNetwork(case.definition, config, vectorised=False)
    assert not lists.vectorised
    for state in case.states:
        expected = reference.step(state)
        actual = lists.step(state)
        # Not approximately: the same operations in the same order give the same floats.
        assert actual == expected
        assert lists.activations == reference.activations
        assert lists.theta == reference.theta


def test_small_weighted_networks_take_the_list_path_and_maes_the_vectorised() -> None:
    definition = NetworkDefinition("tiny", ("p", "q"), ("q",), (Behaviour("b", ("p",), ("q",)),))
    assert not BehaviourNetwork(definition).vectorised
    assert BehaviourNetwork(definition, EngineConfig.maes()).vectorised
    with pytest.raises(ValueError, match="weighted variant only"):
        BehaviourNetwork(definition, EngineConfig.maes(), vectorised=False)


@settings(max_examples=200, deadline=None)
@given(cases(), st.integers(2, 40))
def test_a_state_held_for_many_steps_gives_the_reference_s_traces(case: Case, repeats: int) -> None:
    # A held state lets the activation settle; steps that would change nothing are
    # skipped, and must still give what the reference computes.
    config = replace(case.config, variant=Variant.WEIGHTED)
    reference = ReferenceNetwork(case.definition, config)
    lists = BehaviourNetwork(case.definition, config, vectorised=False)
    for state in case.states:
        for _ in range(repeats):
            assert lists.step(state) == reference.step(state)
            assert lists.activations == reference.activations
            assert lists.theta == reference.theta


def test_a_settled_network_skips_the_arithmetic_and_decides_the_same() -> None:
    definition = NetworkDefinition(
        "chain",
        ("start", "middle", "goal"),
        ("goal",),
        (
            Behaviour("first", ("start",), ("middle",)),
            Behaviour("second", ("middle",), ("goal",), ("start",)),
        ),
    )
    # a strong goal drives both activations to the bound, where they stay exactly
    config = replace(EngineConfig(), w_g=40.0)
    reference = ReferenceNetwork(definition, config)
    lists = BehaviourNetwork(definition, config, vectorised=False)
    state = {"start": True, "middle": False, "goal": False}
    settled_at = None
    for step in range(30):
        assert lists.step(state) == reference.step(state)
        if settled_at is None and lists._still is not None:
            settled_at = step
    assert settled_at is not None and settled_at < 10  # the shortcut was taken
    assert lists.activations == {"first": 100.0, "second": 100.0}
    # a new state computes again, from the settled activation
    moved = {"start": True, "middle": True, "goal": False}
    assert lists.step(moved) == reference.step(moved)
    assert lists._still is None or lists.activations == reference.activations
    lists.reset()
    reference.reset()
    assert lists.step(state) == reference.step(state)


@settings(max_examples=200, deadline=None)
@given(cases(), st.integers(2, 6))
def test_compiled_steps_equal_the_reference_bit_for_bit(case: Case, cycles: int) -> None:
    # Cycling through the states sees each set of true propositions again from another
    # kept activation: from its second step on it runs as compiled straight-line code.
    config = replace(case.config, variant=Variant.WEIGHTED)
    reference = ReferenceNetwork(case.definition, config)
    lists = BehaviourNetwork(case.definition, config, vectorised=False)
    for _ in range(cycles):
        for state in case.states:
            assert lists.step(state) == reference.step(state)
            assert lists.activations == reference.activations
            assert lists.theta == reference.theta


def test_networks_of_one_structure_share_their_compiled_steps() -> None:
    definition = NetworkDefinition(
        "pair",
        ("start", "middle", "goal"),
        ("goal",),
        (
            Behaviour("first", ("start",), ("middle",)),
            Behaviour("second", ("middle",), ("goal",), ("start",)),
        ),
    )
    # Ordinary weights: the activations keep changing for a while, so steps compute.
    first = BehaviourNetwork(definition)
    state = {"start": True, "middle": False, "goal": False}
    for _ in range(3):
        first.step(state)
    (inputs,) = first._inputs.values()
    assert inputs.spread is not None  # compiled on the second step
    second = BehaviourNetwork(definition)
    assert second._inputs is first._inputs  # a new controller reuses it
    reference = ReferenceNetwork(definition, EngineConfig())
    for _ in range(5):
        assert second.step(state) == reference.step(state)
    other = BehaviourNetwork(definition, replace(EngineConfig(), w_g=3.0))
    assert other._inputs is not first._inputs  # another config, other tables
