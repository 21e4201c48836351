"""Maes' links of the hand-built 4-behaviour network, counted by hand."""

from __future__ import annotations

import numpy as np

from app.behaviour.links import derive_links
from tests.unit.behaviour.toy import TOY

# Rows are "from", columns "to", in the order fetch, carry, drop, rest.


def test_successor_links_count_the_propositions_one_adds_and_the_other_needs() -> None:
    links = derive_links(TOY)
    # fetch adds {b, c}: carry needs both (2), rest needs c (1); carry adds d for drop;
    # rest adds a for fetch; drop adds only the goal g, which nobody needs.
    expected = [
        [0, 2, 0, 1],
        [0, 0, 1, 0],
        [0, 0, 0, 0],
        [1, 0, 0, 0],
    ]
    np.testing.assert_array_equal(links.successor, expected)


def test_predecessor_links_are_the_successor_links_reversed() -> None:
    links = derive_links(TOY)
    expected = [
        [0, 0, 0, 1],
        [2, 0, 0, 0],
        [0, 1, 0, 0],
        [1, 0, 0, 0],
    ]
    np.testing.assert_array_equal(links.predecessor, expected)


def test_conflictor_links_point_at_behaviours_that_delete_a_precondition() -> None:
    links = derive_links(TOY)
    # drop deletes c, which carry and rest need.  carry's own delete of b and drop's
    # own delete of d are not self-links.
    expected = [
        [0, 0, 0, 0],
        [0, 0, 1, 0],
        [0, 0, 0, 0],
        [0, 0, 1, 0],
    ]
    np.testing.assert_array_equal(links.conflictor, expected)
    assert links.behaviours == ("fetch", "carry", "drop", "rest")
