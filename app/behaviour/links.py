"""Link derivation, exactly as Maes defines the links, as numpy matrices.

Matrices are indexed ``[from, to]`` in the definition's behaviour order, and they are
**count-valued**: an entry is the number of propositions that make the link, so a
behaviour that supplies two of another's preconditions passes it twice the energy of
one that supplies one (with one shared proposition a count equals Maes' 0/1 link).

* successor ``S[x, y] = |add(x) ∩ pre(y)|`` — x makes y's preconditions true;
* predecessor ``P[y, x] = S[x, y]`` — the same link read backwards (``P = Sᵀ``);
* conflictor ``C[x, y] = |pre(x) ∩ del(y)|`` — y would undo what x needs.

A behaviour is never linked to itself (the diagonals are 0): a behaviour that uses up
its own precondition, like a grip that deletes ``hands_free``, does not inhibit itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.behaviour.definition import NetworkDefinition

FloatMatrix = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LinkMatrices:
    """The lists and links of one network as matrices (float64, so they enter maths directly).

    ``precondition``, ``add`` and ``delete`` are behaviour × proposition 0/1 matrices;
    ``successor``, ``predecessor`` and ``conflictor`` are behaviour × behaviour counts,
    indexed ``[from, to]``.
    """

    behaviours: tuple[str, ...]
    propositions: tuple[str, ...]
    precondition: FloatMatrix
    add: FloatMatrix
    delete: FloatMatrix
    successor: FloatMatrix
    predecessor: FloatMatrix
    conflictor: FloatMatrix


def _membership(definition: NetworkDefinition, lists: tuple[tuple[str, ...], ...]) -> FloatMatrix:
    index = {p: n for n, p in enumerate(definition.propositions)}
    matrix = np.zeros((len(lists), len(definition.propositions)), dtype=np.float64)
    for i, entries in enumerate(lists):
        for proposition in entries:
            matrix[i, index[proposition]] = 1.0
    return matrix


def derive_links(definition: NetworkDefinition) -> LinkMatrices:
    """Derive the list matrices and Maes' three link matrices of ``definition``."""
    pre = _membership(definition, tuple(b.preconditions for b in definition.behaviours))
    add = _membership(definition, tuple(b.add_list for b in definition.behaviours))
    delete = _membership(definition, tuple(b.delete_list for b in definition.behaviours))
    successor = add @ pre.T
    conflictor = pre @ delete.T
    np.fill_diagonal(successor, 0.0)
    np.fill_diagonal(conflictor, 0.0)
    return LinkMatrices(
        behaviours=definition.behaviour_names,
        propositions=definition.propositions,
        precondition=pre,
        add=add,
        delete=delete,
        successor=successor,
        predecessor=successor.T.copy(),
        conflictor=conflictor,
    )
