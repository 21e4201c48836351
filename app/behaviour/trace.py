"""The per-step record of an action selection, for the dashboard and the experiments."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class StepTrace:
    """What one network did in one step, and why.

    * ``activations`` — every behaviour's activation after spreading, by name, in
      definition order;
    * ``theta`` — the threshold the selection was made at (the configured θ, or θ after
      ``theta_lowerings`` lowerings of 10%); when nothing was executable it is the
      threshold the step started from;
    * ``executable`` — behaviours whose preconditions were all true, in definition order;
    * ``chosen`` — the selected behaviour, ``None`` when nothing was selected;
    * ``true_propositions`` — the environment propositions that held this step;
    * ``reason`` — one short sentence a person can read on the dashboard.
    """

    network: str
    activations: Mapping[str, float]
    theta: float
    theta_lowerings: int
    executable: tuple[str, ...]
    chosen: str | None
    reason: str
    true_propositions: tuple[str, ...] = ()


def selection_reason(
    chosen: str | None,
    activation: float,
    theta: float,
    lowerings: int,
    executable: tuple[str, ...],
) -> str:
    """The trace's human sentence, shared by both engines so their traces read the same."""
    if not executable:
        return "no behaviour is executable (no behaviour has all its preconditions true)"
    if chosen is None:
        return f"no executable behaviour rose above θ after {lowerings} lowerings (θ={theta:.3g})"
    others = len(executable) - 1
    rivals = f" over {others} other executable" if others else " (the only executable)"
    if lowerings == 0:
        return f"{chosen}: highest executable activation {activation:.3g} > θ={theta:.3g}{rivals}"
    return (
        f"{chosen}: highest executable activation {activation:.3g}{rivals}, "
        f"above θ only after {lowerings} lowerings to θ={theta:.3g}"
    )
