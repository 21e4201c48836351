"""The map prior of leg costs: measured on the world file, learned runs take over."""

from __future__ import annotations

import pytest

from app.robot.legs import leg_lengths
from app.robot.world import load_world
from app.scheduler.estimates import LEG_PRIOR_STEPS, LegKind, MapPrior, TravelCosts, leg_key
from app.scheduler.model import TravelStat


def test_neighbouring_rooms_are_nearer_than_rooms_across_the_office() -> None:
    lengths = leg_lengths(load_world())
    # room2 and room4 have their doors on either side of the corridor's east end;
    # room1's door is at its west end.
    assert lengths[("room2", "room4")] < lengths[("room2", "room1")] * 0.75
    assert lengths[("room2", "room4")] == pytest.approx(lengths[("room4", "room2")])
    assert {("corridor", r) for r in ("room1", "room2", "room3", "room4")} <= set(lengths)


def test_the_prior_keeps_the_map_proportions_and_learned_runs_take_over() -> None:
    prior = MapPrior.from_lengths(leg_lengths(load_world()))
    mean = sum(prior.legs.values()) / len(prior.legs)
    assert mean == pytest.approx(LEG_PRIOR_STEPS)
    cold = TravelCosts(prior=prior)
    near = cold.leg(LegKind.EMPTY, "room2", "room4")
    far = cold.leg(LegKind.EMPTY, "room2", "room1")
    assert near < far
    # 9 empty runs of room2 → room1 at 400 steps: (prior + 9·400) / 10
    learned = TravelCosts({leg_key(LegKind.EMPTY, "room2", "room1"): TravelStat(400.0, 9)}, prior)
    assert learned.leg(LegKind.EMPTY, "room2", "room1") == pytest.approx((far + 3600) / 10)
    # the loaded leg has no runs of its own yet: the empty runs count
    assert learned.leg(LegKind.LOADED, "room2", "room1") == pytest.approx((far + 3600) / 10)
