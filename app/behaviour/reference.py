"""The reference engine: plain loops over behaviours, to be read against the equations.

This is the oracle the vectorised :class:`~app.behaviour.engine.BehaviourNetwork` is
tested against; it derives its links from the lists itself (it does not use
``links.py``) and never uses numpy.  It is far too slow for large networks and is not
what the robot runs.

Weighted variant, one step (SPEC §2), with ``x_j`` = 1 when behaviour j is executable::

    Eq (1)  A_i = (1 - decay)·A_i(previous step) + w_e·Σ_n E[i,n] + w_g·Σ_m G[i,m]
    Eq (2)  repeat `rounds` times, all behaviours at once:
            A_i ← A_i + w_s·Σ_j S[j→i]·x_j·A_j          (executable j spreads forward)
                      + w_p·Σ_j P[j→i]·(1 - x_j)·A_j    (non-executable j spreads backward)
                      - w_c·Σ_j C[j→i]·A_j              (every j inhibits its conflictors)
            then clip A to [0, activation_max]

Maes variant: see ``docs/BEHAVIOUR.md`` and :meth:`ReferenceNetwork._maes`.
"""

from __future__ import annotations

from collections.abc import Mapping

from app.behaviour.config import EngineConfig, Variant
from app.behaviour.definition import NetworkDefinition
from app.behaviour.trace import StepTrace, selection_reason

IncomingLinks = dict[str, list[tuple[str, int]]]
"""For each behaviour i, the (j, count) pairs of the links j → i, count > 0."""


class ReferenceNetwork:
    """A behaviour network evaluated with loops.  Same contract as ``BehaviourNetwork``."""

    def __init__(self, definition: NetworkDefinition, config: EngineConfig | None = None) -> None:
        self.definition = definition
        self.config = config if config is not None else EngineConfig()
        names = definition.behaviour_names
        lists = {b.name: b for b in definition.behaviours}
        self._incoming_successor: IncomingLinks = {i: [] for i in names}
        self._incoming_predecessor: IncomingLinks = {i: [] for i in names}
        self._incoming_conflictor: IncomingLinks = {i: [] for i in names}
        for x in names:
            for y in names:
                if x == y:
                    continue
                # Successor x → y: propositions x adds that y needs.
                shared = len(set(lists[x].add_list) & set(lists[y].preconditions))
                if shared:
                    self._incoming_successor[y].append((x, shared))
                    # The predecessor link runs the other way, y → x.
                    self._incoming_predecessor[x].append((y, shared))
                # Conflictor x → y: propositions x needs that y deletes.
                clash = len(set(lists[x].preconditions) & set(lists[y].delete_list))
                if clash:
                    self._incoming_conflictor[y].append((x, clash))
        self._activation: dict[str, float] = {}
        self._theta = self.config.theta
        self.reset()

    def reset(self) -> None:
        """Forget all activation and restore θ to its configured value."""
        self._activation = {name: 0.0 for name in self.definition.behaviour_names}
        self._theta = self.config.theta

    @property
    def activations(self) -> dict[str, float]:
        """The activation of every behaviour after the last step, by name."""
        return dict(self._activation)

    @property
    def theta(self) -> float:
        """The threshold the next step will start from."""
        return self._theta

    def step(self, state: Mapping[str, bool]) -> StepTrace:
        """Spread activation for the propositions in ``state`` and select a behaviour."""
        true = set(self.definition.true_propositions(state))
        executable = {
            b.name: all(p in true for p in b.preconditions) for b in self.definition.behaviours
        }
        if self.config.variant is Variant.MAES:
            self._activation = self._maes(true, executable)
        else:
            self._activation = self._weighted(true, executable)
        return self._select(true, executable)

    def _clip(self, value: float) -> float:
        return min(max(value, 0.0), self.config.activation_max)

    def _weighted(self, true: set[str], executable: dict[str, bool]) -> dict[str, float]:
        c = self.config
        activation: dict[str, float] = {}
        for behaviour in self.definition.behaviours:
            # Eq (1): E[i,n] = 1 for each true precondition, G[i,m] = 1 for each active
            # goal (one not yet achieved) in the add list.
            from_environment = sum(1 for p in behaviour.preconditions if p in true)
            from_goals = sum(
                1 for g in self.definition.goals if g not in true and g in behaviour.add_list
            )
            kept = (1.0 - c.decay) * self._activation[behaviour.name]
            activation[behaviour.name] = self._clip(
                kept + c.w_e * from_environment + c.w_g * from_goals
            )
        for _ in range(c.rounds):
            spread: dict[str, float] = {}
            for i in self.definition.behaviour_names:
                total = activation[i]
                for j, count in self._incoming_successor[i]:
                    if executable[j]:
                        total += c.w_s * count * activation[j]
                for j, count in self._incoming_predecessor[i]:
                    if not executable[j]:
                        total += c.w_p * count * activation[j]
                for j, count in self._incoming_conflictor[i]:
                    total -= c.w_c * count * activation[j]
                spread[i] = self._clip(total)
            activation = spread
        return activation

    def _maes(self, true: set[str], executable: dict[str, bool]) -> dict[str, float]:
        """Maes' normalised rule.

        Every amount is divided by the number of behaviours that share the proposition
        (``n_pre``, ``n_add``, ``n_del``) and by the size of the receiving behaviour's
        list, so no behaviour gains just by having long lists.  Input: φ per true
        precondition, γ per unachieved goal in the add list, -δ per achieved (protected)
        goal in the delete list.  Spreading: executable j passes (φ/γ)·A_j forward via
        each *false* p in add(j) ∩ pre(i); non-executable j passes A_j backward via each
        *false* p in pre(j) ∩ add(i); every j takes (δ/γ)·A_j from i via each *true* p in
        pre(j) ∩ del(i).  After the step the mean activation is brought down to π.
        """
        c = self.config
        behaviours = self.definition.behaviours
        n_pre = {
            p: sum(1 for b in behaviours if p in b.preconditions)
            for p in self.definition.propositions
        }
        n_add = {
            p: sum(1 for b in behaviours if p in b.add_list) for p in self.definition.propositions
        }
        n_del = {
            p: sum(1 for b in behaviours if p in b.delete_list)
            for p in self.definition.propositions
        }

        activation: dict[str, float] = {}
        for b in behaviours:
            total = self._activation[b.name]
            for p in b.preconditions:
                if p in true:
                    total += c.phi / (n_pre[p] * len(b.preconditions))
            for g in self.definition.goals:
                if g not in true and g in b.add_list:
                    total += c.gamma / (n_add[g] * len(b.add_list))
                if g in true and g in b.delete_list:
                    total -= c.delta / (n_del[g] * len(b.delete_list))
            activation[b.name] = max(total, 0.0)

        for _ in range(c.rounds):
            spread: dict[str, float] = {}
            for i in behaviours:
                total = activation[i.name]
                for j in behaviours:
                    if j.name == i.name:
                        continue
                    a_j = activation[j.name]
                    if executable[j.name]:
                        for p in j.add_list:
                            if p not in true and p in i.preconditions:
                                total += (c.phi / c.gamma) * a_j / (n_pre[p] * len(i.preconditions))
                    else:
                        for p in j.preconditions:
                            if p not in true and p in i.add_list:
                                total += a_j / (n_add[p] * len(i.add_list))
                    for p in j.preconditions:
                        if p in true and p in i.delete_list:
                            total -= (c.delta / c.gamma) * a_j / (n_del[p] * len(i.delete_list))
                spread[i.name] = max(total, 0.0)
            activation = spread

        mean = sum(activation.values()) / len(activation)
        if mean > c.pi:
            activation = {name: value * c.pi / mean for name, value in activation.items()}
        return activation

    def _select(self, true: set[str], executable: dict[str, bool]) -> StepTrace:
        c = self.config
        candidates = [name for name in self.definition.behaviour_names if executable[name]]
        theta = self._theta
        lowerings = 0
        chosen: str | None = None
        best = 0.0
        if candidates:
            while True:
                above = [n for n in candidates if self._activation[n] > theta + c.tolerance]
                if above:
                    best = max(self._activation[n] for n in above)
                    # Ties (within tolerance) go to the behaviour defined first.
                    chosen = next(n for n in above if self._activation[n] >= best - c.tolerance)
                    break
                if lowerings >= c.max_lowerings:
                    break
                theta *= 1.0 - c.theta_lowering
                lowerings += 1
            # θ is reset after a selection; a step that gave up keeps its lowered θ.
            self._theta = c.theta if chosen is not None else theta
        executable_names = tuple(candidates)
        return StepTrace(
            network=self.definition.name,
            activations=dict(self._activation),
            theta=theta,
            theta_lowerings=lowerings,
            executable=executable_names,
            chosen=chosen,
            reason=selection_reason(chosen, best, theta, lowerings, executable_names),
            true_propositions=tuple(p for p in self.definition.propositions if p in true),
        )
