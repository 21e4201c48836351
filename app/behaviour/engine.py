"""The vectorised behaviour-network engine the robot runs.

Same equations and contract as :mod:`app.behaviour.reference`, computed with numpy
link matrices.  With ``x`` the executable mask and the ``*_in[i, j]`` matrices the
transposes of the ``[from, to]`` link matrices (so row i collects what flows *into* i),
one weighted round of Eq (2) is a single matrix-vector product::

    A ← clip(A + [w_s·S_in | w_p·P_in | -w_c·C_in] · [x∘A ; (1-x)∘A ; A], 0, A_max)

The Maes variant works proposition by proposition (``n`` = behaviours per proposition),
which keeps it O(behaviours × propositions) per round instead of O(behaviours²).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from app.behaviour.config import EngineConfig, Variant
from app.behaviour.definition import NetworkDefinition
from app.behaviour.links import derive_links
from app.behaviour.trace import StepTrace, selection_reason

Vector = NDArray[np.float64]


def _normalised(membership: Vector) -> Vector:
    """``membership[i, p] / (n[p] · |list(i)|)``, 0 where either count is 0 (Maes' division)."""
    per_proposition = membership.sum(axis=0)
    per_behaviour = membership.sum(axis=1)
    denominator = np.outer(per_behaviour, per_proposition)
    out = np.zeros_like(membership)
    np.divide(membership, denominator, out=out, where=denominator > 0)
    return out


class BehaviourNetwork:
    """One behaviour network with its activation state.

    Lifecycle: construct with a validated definition and a config; call :meth:`step`
    once per control cycle with the current propositions; :meth:`reset` to forget the
    activation (e.g. when the module is started again).  ``step`` is pure computation:
    no clock, no I/O, a few tens of microseconds for the paper's modules.
    """

    def __init__(self, definition: NetworkDefinition, config: EngineConfig | None = None) -> None:
        self.definition = definition
        self.config = config if config is not None else EngineConfig()
        self.links = derive_links(definition)
        c = self.config
        links = self.links
        self._names = definition.behaviour_names
        self._proposition_index = {p: n for n, p in enumerate(definition.propositions)}
        self._pre = links.precondition
        goal_columns = [self._proposition_index[g] for g in definition.goals]
        self._goal_columns = np.array(goal_columns, dtype=np.intp)
        self._goal_add = links.add[:, goal_columns]
        # Weighted Eq (2), one stacked matrix: successors, predecessors, conflictors.
        self._spread = np.hstack(
            (c.w_s * links.successor.T, c.w_p * links.predecessor.T, -c.w_c * links.conflictor.T)
        )
        # Maes: the normalised list matrices and the self-terms to remove (no self links).
        self._pre_w = _normalised(links.precondition)
        self._add_w = _normalised(links.add)
        self._del_w = _normalised(links.delete)
        self._goal_add_w = self._add_w[:, goal_columns]
        self._goal_del_w = self._del_w[:, goal_columns]
        self._add_t = links.add.T.copy()
        self._pre_t = links.precondition.T.copy()
        self._self_forward = self._pre_w * links.add
        self._self_backward = self._add_w * links.precondition
        self._self_inhibit = self._del_w * links.precondition
        self._activation: Vector = np.zeros(len(self._names))
        self._theta = c.theta

    def reset(self) -> None:
        """Forget all activation and restore θ to its configured value."""
        self._activation = np.zeros(len(self._names))
        self._theta = self.config.theta

    @property
    def activations(self) -> dict[str, float]:
        """The activation of every behaviour after the last step, by name."""
        return dict(zip(self._names, self._activation.tolist(), strict=True))

    @property
    def theta(self) -> float:
        """The threshold the next step will start from."""
        return self._theta

    def step(self, state: Mapping[str, bool]) -> StepTrace:
        """Spread activation for the propositions in ``state`` and select a behaviour.

        ``state`` maps proposition names to truth (missing = false; an unknown name
        raises ``ValueError``).  Returns the step's trace; ``trace.chosen`` is the
        behaviour to run, or ``None`` when no behaviour is executable.
        """
        true = self.definition.true_propositions(state)
        s = np.zeros(len(self._proposition_index))
        for p in true:
            s[self._proposition_index[p]] = 1.0
        return self._step(s, true)

    def _step(self, s: Vector, true: tuple[str, ...]) -> StepTrace:
        # Executable: no precondition is false.
        executable = (self._pre @ (1.0 - s)) == 0.0
        x = executable.astype(np.float64)
        if self.config.variant is Variant.MAES:
            self._activation = self._maes(s, x)
        else:
            self._activation = self._weighted(s, x)
        return self._select(executable, true)

    def _weighted(self, s: Vector, x: Vector) -> Vector:
        c = self.config
        goal_active = 1.0 - s[self._goal_columns]
        # Eq (1), on top of what is kept from the last step.
        activation = (1.0 - c.decay) * self._activation
        activation = activation + c.w_e * (self._pre @ s) + c.w_g * (self._goal_add @ goal_active)
        self._bound(activation)
        # Eq (2).
        for _ in range(c.rounds):
            forward = x * activation
            stacked = np.concatenate((forward, activation - forward, activation))
            activation = activation + self._spread @ stacked
            self._bound(activation)
        return activation

    def _bound(self, activation: Vector) -> None:
        # Clip to [0, activation_max] in place (two ufuncs: cheaper than np.clip's wrapper).
        np.maximum(activation, 0.0, out=activation)
        np.minimum(activation, self.config.activation_max, out=activation)

    def _maes(self, s: Vector, x: Vector) -> Vector:
        c = self.config
        false = 1.0 - s
        goal_true = s[self._goal_columns]
        activation = self._activation + c.phi * (self._pre_w @ s)
        activation = activation + c.gamma * (self._goal_add_w @ (1.0 - goal_true))
        activation = activation - c.delta * (self._goal_del_w @ goal_true)
        np.maximum(activation, 0.0, out=activation)
        forward_gain = c.phi / c.gamma
        inhibit_gain = c.delta / c.gamma
        for _ in range(c.rounds):
            sending_forward = x * activation
            sending_backward = activation - sending_forward
            forward = self._pre_w @ (false * (self._add_t @ sending_forward))
            forward -= (self._self_forward @ false) * sending_forward
            backward = self._add_w @ (false * (self._pre_t @ sending_backward))
            backward -= (self._self_backward @ false) * sending_backward
            inhibit = self._del_w @ (s * (self._pre_t @ activation))
            inhibit -= (self._self_inhibit @ s) * activation
            activation = activation + forward_gain * forward + backward - inhibit_gain * inhibit
            np.maximum(activation, 0.0, out=activation)
        mean = float(activation.mean())
        if mean > c.pi:
            activation = activation * (c.pi / mean)
        return activation

    def _select(self, executable: NDArray[np.bool_], true: tuple[str, ...]) -> StepTrace:
        c = self.config
        theta = self._theta
        lowerings = 0
        chosen: str | None = None
        best = 0.0
        indices = np.nonzero(executable)[0]
        if indices.size:
            top = float(self._activation[indices].max())
            # θ falls by 10% a round until the best executable behaviour is above it.
            while not top > theta + c.tolerance and lowerings < c.max_lowerings:
                theta *= 1.0 - c.theta_lowering
                lowerings += 1
            if top > theta + c.tolerance:
                values = self._activation[indices]
                above = values > theta + c.tolerance
                best = float(values[above].max())
                # Ties (within tolerance) go to the behaviour defined first.
                first = int(np.nonzero(above & (values >= best - c.tolerance))[0][0])
                chosen = self._names[int(indices[first])]
            self._theta = c.theta if chosen is not None else theta
        executable_names = tuple(self._names[int(i)] for i in indices)
        return StepTrace(
            network=self.definition.name,
            activations=dict(zip(self._names, self._activation.tolist(), strict=True)),
            theta=theta,
            theta_lowerings=lowerings,
            executable=executable_names,
            chosen=chosen,
            reason=selection_reason(chosen, best, theta, lowerings, executable_names),
            true_propositions=true,
        )
