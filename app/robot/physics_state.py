"""Exact save and restore of pymunk's contact state, as plain JSON-able data.

pymunk warm-starts its contact solver with the impulses of the previous step and
keeps them in the space's cached arbiters.  Positions and velocities alone do not
carry them, so a space rebuilt from a pose would solve its first contacts slightly
differently from the original.  pymunk supports exact copies of a space (its
``copy``/pickle support saves the cached arbiters and the space's counters); this
module uses the same pymunk functions but writes shapes as indices into
``space.shapes``, so the result is JSON rather than a pickle.  Both spaces must
have been built with the same shapes in the same order.
"""

from __future__ import annotations

from typing import Any

import pymunk
from pymunk import arbiter as _arbiter
from pymunk._chipmunk_cffi import lib as _lib


def save_contacts(space: pymunk.Space) -> dict[str, Any]:
    """The space's counters and cached contacts (JSON-serialisable)."""
    index = {shape: i for i, shape in enumerate(space.shapes)}
    arbiters = []
    for raw in space._get_arbiters():
        d = _arbiter._arbiter_to_dict(raw, space)
        arbiters.append(
            {
                "a": index[d["a"]],
                "b": index[d["b"]],
                "e": float(d["e"]),
                "u": float(d["u"]),
                "surface_vr": [float(v) for v in d["surface_vr"]],
                "count": int(d["count"]),
                "contacts": [
                    {
                        "r1": [float(v) for v in c["r1"]],
                        "r2": [float(v) for v in c["r2"]],
                        "nMass": float(c["nMass"]),
                        "tMass": float(c["tMass"]),
                        "bounce": float(c["bounce"]),
                        "jnAcc": float(c["jnAcc"]),
                        "jtAcc": float(c["jtAcc"]),
                        "jBias": float(c["jBias"]),
                        "bias": float(c["bias"]),
                        "hash": int(c["hash"]),
                    }
                    for c in d["contacts"]
                ],
                "n": [float(v) for v in d["n"]],
                "swapped": bool(d["swapped"]),
                "stamp": int(d["stamp"]),
                "state": int(d["state"]),
            }
        )
    return {
        "shape_id_counter": int(_lib.cpSpaceGetShapeIDCounter(space._space)),
        "stamp": int(_lib.cpSpaceGetTimestamp(space._space)),
        "time_step": float(_lib.cpSpaceGetCurrentTimeStep(space._space)),
        "arbiters": arbiters,
    }


def load_contacts(space: pymunk.Space, state: dict[str, Any]) -> None:
    """Give ``space`` the counters and cached contacts saved by :func:`save_contacts`."""
    shapes = list(space.shapes)
    _lib.cpSpaceSetTimestamp(space._space, int(state["stamp"]))
    _lib.cpSpaceSetShapeIDCounter(space._space, int(state["shape_id_counter"]))
    _lib.cpSpaceSetCurrentTimeStep(space._space, float(state["time_step"]))
    for raw in state["arbiters"]:
        d = dict(raw)
        d["a"] = shapes[int(raw["a"])]
        d["b"] = shapes[int(raw["b"])]
        d["surface_vr"] = tuple(raw["surface_vr"])
        d["n"] = tuple(raw["n"])
        d["contacts"] = [dict(c, r1=tuple(c["r1"]), r2=tuple(c["r2"])) for c in raw["contacts"]]
        _lib.cpSpaceAddCachedArbiter(space._space, _arbiter._arbiter_from_dict(d, space))
