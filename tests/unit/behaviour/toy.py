"""The hand-built 4-behaviour network the engine tests compute by hand.

fetch: pre {a}     add {b, c}  del {a}
carry: pre {b, c}  add {d}     del {b}
drop:  pre {d}     add {g}     del {c, d}
rest:  pre {c}     add {a}     del {}
Goal: g.
"""

from __future__ import annotations

from app.behaviour.definition import Behaviour, NetworkDefinition

TOY = NetworkDefinition(
    name="toy",
    propositions=("a", "b", "c", "d", "g"),
    goals=("g",),
    behaviours=(
        Behaviour("fetch", ("a",), ("b", "c"), ("a",)),
        Behaviour("carry", ("b", "c"), ("d",), ("b",)),
        Behaviour("drop", ("d",), ("g",), ("c", "d")),
        Behaviour("rest", ("c",), ("a",), ()),
    ),
)
