"""Eq (1), Eq (2) and the threshold rule on the toy network, with hand-computed numbers.

Both engines must give these numbers; every test runs on each.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, NetworkDefinition
from app.behaviour.engine import BehaviourNetwork
from app.behaviour.reference import ReferenceNetwork
from app.behaviour.trace import StepTrace
from tests.unit.behaviour.toy import TOY

Engine = BehaviourNetwork | ReferenceNetwork
EngineFactory = Callable[[NetworkDefinition, EngineConfig], Engine]
ENGINES: list[EngineFactory] = [BehaviourNetwork, ReferenceNetwork]

# w_e=1, w_g=2, w_p=0.5, w_s=0.25, w_c=0.1, one round, nothing kept between steps.
HAND = EngineConfig(w_e=1.0, w_g=2.0, w_p=0.5, w_s=0.25, w_c=0.1, rounds=1, decay=1.0, theta=2.0)
A_AND_C = {"a": True, "c": True}  # b, d and the goal g are false


def _activations(trace: StepTrace) -> list[float]:
    return [trace.activations[name] for name in ("fetch", "carry", "drop", "rest")]


@pytest.mark.parametrize("engine", ENGINES)
def test_eq1_counts_true_preconditions_and_active_goals(engine: EngineFactory) -> None:
    # fetch: a -> 1; carry: c of {b, c} -> 1; drop: no true precondition, but adds the
    # unachieved goal g -> w_g = 2; rest: c -> 1.
    trace = engine(TOY, EngineConfig(w_e=1.0, w_g=2.0, rounds=0, decay=1.0)).step(A_AND_C)
    assert _activations(trace) == pytest.approx([1.0, 1.0, 2.0, 1.0], abs=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_eq2_after_one_round(engine: EngineFactory) -> None:
    # fetch and rest are executable.  From Eq (1) = [1, 1, 2, 1]:
    # fetch = 1 + 0.25·1·rest(1) + 0.5·2·carry(1)  (carry not executable, spreads back) = 2.25
    # carry = 1 + 0.25·2·fetch(1) + 0.5·1·drop(2)                                      = 2.5
    # drop  = 2 - 0.1·carry(1) - 0.1·rest(1)      (both need c, which drop deletes)   = 1.8
    # rest  = 1 + 0.25·1·fetch(1)                                                      = 1.25
    trace = engine(TOY, HAND).step(A_AND_C)
    assert _activations(trace) == pytest.approx([2.25, 2.5, 1.8, 1.25], abs=1e-12)
    assert trace.executable == ("fetch", "rest")
    assert trace.chosen == "fetch"  # carry is higher, but not executable
    assert trace.theta == 2.0
    assert trace.theta_lowerings == 0


@pytest.mark.parametrize("engine", ENGINES)
def test_activation_is_kept_across_steps_with_decay(engine: EngineFactory) -> None:
    # decay 0.5: step 2 starts from half of [2.25, 2.5, 1.8, 1.25] plus Eq (1):
    # [2.125, 2.25, 2.9, 1.625]; one round:
    # fetch = 2.125 + 0.25·1.625 + 0.5·2·2.25 = 4.78125
    # carry = 2.25 + 0.25·2·2.125 + 0.5·2.9   = 4.7625
    # drop  = 2.9 - 0.1·2.25 - 0.1·1.625       = 2.5125
    # rest  = 1.625 + 0.25·2.125               = 2.15625
    network = engine(
        TOY, EngineConfig(w_e=1, w_g=2, w_p=0.5, w_s=0.25, w_c=0.1, rounds=1, decay=0.5)
    )
    network.step(A_AND_C)
    trace = network.step(A_AND_C)
    assert _activations(trace) == pytest.approx([4.78125, 4.7625, 2.5125, 2.15625], abs=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_activation_is_clipped_to_its_maximum(engine: EngineFactory) -> None:
    config = EngineConfig(
        w_e=1, w_g=2, w_p=0.5, w_s=0.25, w_c=0.1, rounds=1, decay=1.0, activation_max=2.0
    )
    trace = engine(TOY, config).step(A_AND_C)
    assert _activations(trace) == pytest.approx([2.0, 2.0, 1.8, 1.25], abs=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_theta_falls_by_ten_percent_until_a_behaviour_is_above_it(engine: EngineFactory) -> None:
    # The best executable activation is fetch's 2.25; θ = 3 -> 2.7 -> 2.43 -> 2.187.
    config = EngineConfig(w_e=1, w_g=2, w_p=0.5, w_s=0.25, w_c=0.1, rounds=1, decay=1.0, theta=3.0)
    trace = engine(TOY, config).step(A_AND_C)
    assert trace.chosen == "fetch"
    assert trace.theta_lowerings == 3
    assert trace.theta == pytest.approx(2.187, abs=1e-12)
    assert "3 lowerings" in trace.reason


@pytest.mark.parametrize("engine", ENGINES)
def test_theta_is_reset_after_a_selection(engine: EngineFactory) -> None:
    config = EngineConfig(w_e=1, w_g=2, w_p=0.5, w_s=0.25, w_c=0.1, rounds=1, decay=1.0, theta=3.0)
    network = engine(TOY, config)
    network.step(A_AND_C)
    assert network.theta == 3.0
    # Had θ stayed at 2.187, 2.25 would pass at once; from 3 it takes 3 lowerings again.
    second = network.step(A_AND_C)
    assert second.theta_lowerings == 3


@pytest.mark.parametrize("engine", ENGINES)
def test_nothing_executable_selects_nothing_and_says_so(engine: EngineFactory) -> None:
    network = engine(TOY, HAND)
    trace = network.step({"g": True})
    assert trace.chosen is None
    assert trace.executable == ()
    assert trace.theta == 2.0
    assert "no behaviour is executable" in trace.reason


@pytest.mark.parametrize("engine", ENGINES)
def test_maes_variant_one_step_by_hand(engine: EngineFactory) -> None:
    # φ=20, γ=70, δ=50, π=20, θ=45, one round.  Input: fetch 20/(1·1) = 20,
    # carry 20/(2·2) = 5 (c is shared by carry and rest), rest 20/(2·1) = 10, and the
    # goal g to drop: 70/(1·1) = 70.  Spreading from [20, 5, 70, 10]:
    # forward  fetch -> carry via false b: (20/70)·20/(1·2) = 20/7
    # backward carry -> fetch via false b: 5/(1·2) = 2.5; drop -> carry via false d: 70
    # inhibit  carry, rest -> drop via true c: (50/70)·(5 + 10)/(1·2) = 750/140
    # = [22.5, 75 + 20/7, 70 - 750/140, 10]; mean 43.75 > π, scaled by 20/43.75.
    trace = engine(TOY, EngineConfig.maes()).step(A_AND_C)
    scale = 20.0 / 43.75
    expected = [
        22.5 * scale,
        (75.0 + 20.0 / 7.0) * scale,
        (70.0 - 750.0 / 140.0) * scale,
        10.0 * scale,
    ]
    assert _activations(trace) == pytest.approx(expected, abs=1e-9)
    # fetch (72/7 ≈ 10.29) is the best executable; 45·0.9^14 ≈ 10.29 is not below it,
    # 45·0.9^15 ≈ 9.27 is.
    assert trace.chosen == "fetch"
    assert trace.theta_lowerings == 15
    assert trace.theta == pytest.approx(45.0 * 0.9**15, rel=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_ties_go_to_the_behaviour_defined_first(engine: EngineFactory) -> None:
    twins = NetworkDefinition(
        "twins",
        ("a", "g"),
        ("g",),
        (Behaviour("left", ("a",), ("g",)), Behaviour("right", ("a",), ("g",))),
    )
    trace = engine(twins, EngineConfig(theta=1.0)).step({"a": True})
    assert trace.activations["left"] == pytest.approx(trace.activations["right"])
    assert trace.chosen == "left"


def test_config_rejects_out_of_range_values() -> None:
    with pytest.raises(ValueError, match="decay must be in"):
        EngineConfig(decay=1.5)
    with pytest.raises(ValueError, match="theta must be > 0"):
        EngineConfig(theta=0.0)
