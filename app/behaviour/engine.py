"""The vectorised behaviour-network engine the robot runs.

Same equations and contract as :mod:`app.behaviour.reference`, computed with numpy
link matrices.  With ``x`` the executable mask and the ``*_in[i, j]`` matrices the
transposes of the ``[from, to]`` link matrices (so row i collects what flows *into* i),
one weighted round of Eq (2) is a single matrix-vector product::

    A ← clip(A + [w_s·S_in | w_p·P_in | -w_c·C_in] · [x∘A ; (1-x)∘A ; A], 0, A_max)

The Maes variant works proposition by proposition (``n`` = behaviours per proposition),
which keeps it O(behaviours × propositions) per round instead of O(behaviours²).

Small networks (the robot's modules have 2–7 behaviours) are computed with plain floats
over precomputed link lists instead: for a handful of behaviours numpy's per-call
overhead costs more than the arithmetic, and a control step runs three networks.  The
list path does the reference's arithmetic in the reference's order (same products, same
sums, same clipping), so its activations equal the reference's bit for bit; which path
runs never changes a selection.  A set of true propositions seen again gets its Eq (1)–(2)
as one generated straight-line function (no loops, no index look-ups: the same operations
on the same operands in the same order), and networks of an equal structure — a module's
controller is rebuilt for every module of a sequence — share those tables and functions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from app.behaviour.config import EngineConfig, Variant
from app.behaviour.definition import NetworkDefinition
from app.behaviour.links import derive_links
from app.behaviour.trace import StepTrace, selection_reason

Vector = NDArray[np.float64]

SMALL_NETWORK = 32
"""Weighted networks with at most this many behaviours take the list path (see above)."""

Links = tuple[tuple[int, float], ...]
"""(j, weight × link count) pairs of links j → i, in j order."""

Incoming = tuple[Links, ...]
"""For each behaviour i, the (j, weight × link count) pairs of the links j → i, in j order."""

Spread = Callable[[list[float]], list[float]]
"""Eq (1)-(2) of one set of true propositions: the kept activation in, the new one out."""

COMPILE_AFTER = 2
"""A set of true propositions gets its compiled Eq (1)-(2) on its second step (compiling
costs some tens of steps; the robot's networks see a dozen sets again and again)."""


@dataclass(slots=True)
class _StepInputs:
    """What a step needs that depends on the true propositions alone (see
    :meth:`BehaviourNetwork._eq1_inputs`)."""

    products: tuple[tuple[float, float], ...]
    """Per behaviour, Eq (1)'s two products (environment, goals)."""
    inflows: tuple[tuple[tuple[int, float], ...], ...]
    """Per behaviour, the (j, signed weight) links flowing into it this step."""
    true: tuple[str, ...]
    """The true propositions in definition order (the trace's)."""
    candidates: tuple[int, ...]
    """The executable behaviours' indices..."""
    names: tuple[str, ...]
    """...and names."""
    steps: int = 0
    """How many steps have computed Eq (1)-(2) from these inputs."""
    spread: Spread | None = None
    """Eq (1)-(2) compiled (:func:`_compile_spread`), from the :data:`COMPILE_AFTER`-th step."""


_STATE_CACHE = 1024
"""How many sets of true propositions a network structure remembers the step inputs of."""

_SHARED_TABLES = 256
"""How many network structures (definition and config) the process keeps tables for."""


@dataclass(slots=True)
class _ListTables:
    """The list path's tables of one network structure, shared by every network built
    from an equal definition and config (a module's controller is rebuilt for every
    module of a sequence; its tables and compiled steps need not be)."""

    bits: dict[str, int]
    pre_masks: tuple[int, ...]
    goal_add_masks: tuple[int, ...]
    in_links: tuple[tuple[Links, Links, Links], ...]
    """Per behaviour, its incoming successor, predecessor and conflictor links."""
    inputs: dict[int, _StepInputs] = field(default_factory=dict)


_shared: dict[object, _ListTables] = {}


def _structure(definition: NetworkDefinition, config: EngineConfig) -> object:
    """What the list path's tables depend on: names, lists and goals (not the actions)."""
    return (
        definition.name,
        definition.propositions,
        definition.goals,
        tuple((b.name, b.preconditions, b.add_list, b.delete_list) for b in definition.behaviours),
        config,
    )


def _compile_spread(
    products: Sequence[tuple[float, float]],
    inflows: Sequence[Sequence[tuple[int, float]]],
    keep: float,
    top: float,
    rounds: int,
) -> Spread:
    """Eq (1)-(2) for one set of true propositions, as one straight-line function.

    The generated code does the list loop's arithmetic with the same operands in the
    same order — ``keep × kept + from_environment + from_goals``, clipped; then per
    round and behaviour its own activation plus each inflow's ``weight × activation``
    left to right, clipped as ``min(max(v, 0), top)`` would — so it returns the same
    floats bit for bit.  Constants are written with ``repr``, which reads back exactly.
    """
    n = len(products)
    lines = ["def spread(kept):"]
    names = [f"k{i}" for i in range(n)]
    if n:
        lines.append(f"    {', '.join(names)}, = kept")
    current = []
    for i, (from_environment, from_goals) in enumerate(products):
        v = f"a0_{i}"
        lines.append(f"    {v} = {keep!r} * k{i} + ({from_environment!r}) + ({from_goals!r})")
        lines.append(f"    {v} = 0.0 if {v} < 0.0 else {v}")
        lines.append(f"    {v} = {top!r} if {top!r} < {v} else {v}")
        current.append(v)
    for r in range(1, rounds + 1):
        spread = []
        for i, inflow in enumerate(inflows):
            v = f"a{r}_{i}"
            terms = "".join(f" + ({weight!r}) * {current[j]}" for j, weight in inflow)
            lines.append(f"    {v} = {current[i]}{terms}")
            lines.append(f"    {v} = 0.0 if {v} < 0.0 else {v}")
            lines.append(f"    {v} = {top!r} if {top!r} < {v} else {v}")
            spread.append(v)
        current = spread
    lines.append(f"    return [{', '.join(current)}]")
    namespace: dict[str, Spread] = {}
    exec(compile("\n".join(lines), "<behaviour network step>", "exec"), namespace)
    return namespace["spread"]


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

    def __init__(
        self,
        definition: NetworkDefinition,
        config: EngineConfig | None = None,
        *,
        vectorised: bool | None = None,
    ) -> None:
        """``vectorised`` forces the numpy path (True) or the list path (False, weighted
        variant only); by default small weighted networks take the list path."""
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
        if vectorised is None:
            vectorised = c.variant is Variant.MAES or len(self._names) > SMALL_NETWORK
        if not vectorised and c.variant is Variant.MAES:
            raise ValueError("the list path computes the weighted variant only")
        self.vectorised = vectorised
        self._prepare_lists()
        self._activation: Vector = np.zeros(len(self._names))
        self._values: list[float] = [0.0] * len(self._names)
        self._still: int | None = None
        """The true propositions (bits) of the last step, when that step left every
        activation exactly as it found it: the same state again gives the same values."""
        self._theta = c.theta
        self._last: tuple[float, StepTrace] | None = None
        """The θ the last list-path step started from, and its trace."""

    def _prepare_lists(self) -> None:
        """The list path's tables: proposition bit masks and each behaviour's incoming links
        (shared by the networks of an equal structure, see :class:`_ListTables`)."""
        c = self.config
        key = _structure(self.definition, c)
        tables = _shared.get(key)
        if tables is None:
            if len(_shared) >= _SHARED_TABLES:
                _shared.clear()
            tables = _shared[key] = self._list_tables()
        self._bits = tables.bits
        self._pre_masks = tables.pre_masks
        self._goal_add_masks = tables.goal_add_masks
        self._in_links = tables.in_links
        self._inputs = tables.inputs

    def _list_tables(self) -> _ListTables:
        c = self.config
        links = self.links
        bit = {p: 1 << n for n, p in enumerate(self.definition.propositions)}
        n = len(self._names)

        def incoming(matrix: Vector, weight: float) -> Incoming:
            # The reference multiplies weight × count first, then the activation: same here.
            return tuple(
                tuple((j, weight * int(matrix[j, i])) for j in range(n) if j != i and matrix[j, i])
                for i in range(n)
            )

        return _ListTables(
            bits=bit,
            pre_masks=tuple(
                sum(bit[p] for p in b.preconditions) for b in self.definition.behaviours
            ),
            goal_add_masks=tuple(
                sum(bit[g] for g in self.definition.goals if g in b.add_list)
                for b in self.definition.behaviours
            ),
            in_links=tuple(
                zip(
                    incoming(links.successor, c.w_s),
                    incoming(links.predecessor, c.w_p),
                    incoming(links.conflictor, c.w_c),
                    strict=True,
                )
            ),
        )

    def reset(self) -> None:
        """Forget all activation and restore θ to its configured value."""
        self._activation = np.zeros(len(self._names))
        self._values = [0.0] * len(self._names)
        self._still = None
        self._last = None
        self._theta = self.config.theta

    @property
    def activations(self) -> dict[str, float]:
        """The activation of every behaviour after the last step, by name."""
        values = self._activation.tolist() if self.vectorised else self._values
        return dict(zip(self._names, values, strict=True))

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
        if not self.vectorised:
            return self._step_lists(self._holds(state))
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

    def _holds(self, state: Mapping[str, bool]) -> int:
        """The propositions ``state`` marks true, as bits (an unknown name raises, as
        :meth:`NetworkDefinition.true_propositions` does)."""
        bit = self._bits
        holds = 0
        for name, value in state.items():
            mask = bit.get(name)
            if mask is None:
                self.definition.true_propositions(state)  # raises ValueError naming it
                continue
            if value:
                holds |= mask
        return holds

    def _step_lists(self, holds: int) -> StepTrace:
        """One weighted step on plain floats, in the reference's order of operations."""
        inputs = self._inputs.get(holds)
        if inputs is None:
            inputs = self._remember(self._inputs, holds, self._eq1_inputs(holds))
        if holds == self._still:
            # Eq (1)-(2) are a function of the kept activation and the true
            # propositions; both are those of the last step, which changed nothing.
            last = self._last
            if last is not None and last[0] == self._theta:
                # ...and so is the selection, from the same θ: the last step's trace.
                return last[1]
            return self._select_lists(self._values, inputs)
        spread = inputs.spread
        if spread is None:
            inputs.steps += 1
            if inputs.steps < COMPILE_AFTER:
                activation = self._spread_loop(inputs)
            else:
                c = self.config
                spread = inputs.spread = _compile_spread(
                    inputs.products, inputs.inflows, 1.0 - c.decay, c.activation_max, c.rounds
                )
                activation = spread(self._values)
        else:
            activation = spread(self._values)
        self._still = holds if activation == self._values else None
        self._values = activation
        return self._select_lists(activation, inputs)

    def _spread_loop(self, inputs: _StepInputs) -> list[float]:
        """Eq (1)-(2) by loops over the link lists: what :func:`_compile_spread` unrolls."""
        c = self.config
        keep = 1.0 - c.decay
        top = c.activation_max
        # Eq (1) on top of what is kept from the last step.  Clipping is written out as
        # min(max(v, 0), top) would do it (the first argument wins ties).
        activation = []
        for kept, (from_environment, from_goals) in zip(self._values, inputs.products, strict=True):
            value = keep * kept + from_environment + from_goals
            value = 0.0 if value < 0.0 else value
            activation.append(top if top < value else value)
        # Eq (2), `rounds` times, every behaviour at once.
        for _ in range(c.rounds):
            spread = []
            for total, inflow in zip(activation, inputs.inflows, strict=True):
                for j, weight in inflow:
                    total += weight * activation[j]
                total = 0.0 if total < 0.0 else total
                spread.append(top if top < total else total)
            activation = spread
        return activation

    def _eq1_inputs(self, holds: int) -> _StepInputs:
        """What a step's arithmetic needs that depends on the true propositions only.

        * per behaviour, Eq (1)'s two products — w_e × true preconditions and w_g ×
          unachieved goals in the add list (added to the kept activation in this
          order) — and the links flowing into it this step, in the reference's order:
          executable successors, then non-executable predecessors, then conflictors
          with their weight negated (subtracting a product is adding its negation,
          exactly);
        * the true propositions in definition order (the trace's), and the executable
          behaviours' indices and names.
        """
        c = self.config
        products = tuple(
            (c.w_e * (pre & holds).bit_count(), c.w_g * (adds & ~holds).bit_count())
            for pre, adds in zip(self._pre_masks, self._goal_add_masks, strict=True)
        )
        executable = tuple(pre & holds == pre for pre in self._pre_masks)
        inflows = tuple(
            tuple(
                [(j, w) for j, w in successors if executable[j]]
                + [(j, w) for j, w in predecessors if not executable[j]]
                + [(j, -w) for j, w in conflictors]
            )
            for successors, predecessors, conflictors in self._in_links
        )
        bit = self._bits
        true = tuple(p for p in self.definition.propositions if holds & bit[p])
        candidates = tuple(i for i, ok in enumerate(executable) if ok)
        names = tuple(self._names[i] for i in candidates)
        return _StepInputs(products, inflows, true, candidates, names)

    @staticmethod
    def _remember(cache: dict[int, _StepInputs], key: int, value: _StepInputs) -> _StepInputs:
        # A network sees few distinct states; the bound only guards against many.
        if len(cache) >= _STATE_CACHE:
            cache.clear()
        cache[key] = value
        return value

    def _select_lists(self, activation: list[float], inputs: _StepInputs) -> StepTrace:
        c = self.config
        names = self._names
        true, candidates, executable_names = inputs.true, inputs.candidates, inputs.names
        theta_in = theta = self._theta
        lowerings = 0
        chosen: str | None = None
        best = 0.0
        if candidates:
            if len(candidates) == 1:
                top = activation[candidates[0]]
            else:
                top = max([activation[i] for i in candidates])
            # θ falls by 10% a round until the best executable behaviour is above it.
            while not top > theta + c.tolerance and lowerings < c.max_lowerings:
                theta *= 1.0 - c.theta_lowering
                lowerings += 1
            if top > theta + c.tolerance:
                best = top
                # Ties (within tolerance) go to the behaviour defined first.
                above, level = theta + c.tolerance, best - c.tolerance
                for i in candidates:
                    value = activation[i]
                    if value > above and value >= level:
                        chosen = names[i]
                        break
            self._theta = c.theta if chosen is not None else theta
        trace = StepTrace(
            network=self.definition.name,
            activations=dict(zip(names, activation, strict=True)),
            theta=theta,
            theta_lowerings=lowerings,
            executable=executable_names,
            chosen=chosen,
            reason=selection_reason(chosen, best, theta, lowerings, executable_names),
            true_propositions=true,
        )
        self._last = (theta_in, trace)
        return trace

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
