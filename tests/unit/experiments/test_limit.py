"""The limit's pure parts: which runs beat it, and the seeds it is measured with."""

from __future__ import annotations

from app.experiments.limit import OrderCost, TravelTable, limit_beaten, noise_seeds


def _cost(steps: int, met: int = 3) -> OrderCost:
    return OrderCost((1, 2, 3), steps, (steps // 3, 2 * steps // 3, steps), met)


def test_a_run_below_the_cheapest_order_beats_the_limit() -> None:
    best, on_time = _cost(3000, met=2), _cost(3200)
    assert limit_beaten(best, on_time, [(2999, False)])
    assert not limit_beaten(best, on_time, [(3000, False), (3100, False)])


def test_a_run_on_time_below_the_cheapest_on_time_order_beats_the_limit() -> None:
    best, on_time = _cost(3000, met=2), _cost(3200)
    # cheaper than every order that meets all deadlines, and met them all: beaten
    assert limit_beaten(best, on_time, [(3100, True)])
    # as cheap, but late: the cheaper late orders explain it
    assert not limit_beaten(best, on_time, [(3100, False), (3200, True)])
    # no order meets every deadline: only the cheapest order counts
    assert not limit_beaten(best, None, [(3100, True)])


def test_noise_seeds_start_with_the_seed_and_are_distinct() -> None:
    seeds = noise_seeds(4, 3)
    assert seeds[0] == 4 and len(set(seeds)) == 3
    assert noise_seeds(4, 3) == seeds
    assert not set(noise_seeds(1, 3)) & set(noise_seeds(2, 3))


def test_the_travel_table_reports_its_noise_seeds() -> None:
    table = TravelTable({}, {}, {}, (), (1, 7920))
    assert table.to_json()["noise_seeds"] == [1, 7920]
