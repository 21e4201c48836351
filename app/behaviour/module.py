"""The module lifecycle: one behaviour network with one goal, driven by percepts.

Contract of every :class:`BehaviourModule` (compare py_trees' behaviour hooks):

* **construct** with its parameters (e.g. the target room and its door colour) — builds
  and validates the network; reads no sensor;
* :meth:`~BehaviourModule.reset` — call before (re)starting the module: clears the
  activation, the module's small memory and the stuck count;
* :meth:`~BehaviourModule.step` — call once per control cycle with the step's percept;
  it computes the propositions, runs the engine (Eq (1)–(2) and the threshold rule) and
  returns at once with a :class:`ModuleStep` (command, trace, status).  It never
  blocks, sleeps or reads a clock; the module's time is the number of steps seen.

The :class:`~app.behaviour.controller.ModuleController` uses the two halves of ``step``,
:meth:`~BehaviourModule.propose` and :meth:`~BehaviourModule.conclude`, so that it can
arbitrate between modules before the stuck count is updated.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Generic, Protocol, TypeVar

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, BehaviourRole, NetworkDefinition
from app.behaviour.engine import BehaviourNetwork
from app.behaviour.sensing import check_percept
from app.behaviour.trace import StepTrace
from app.core.percept import MotorCommand, Percept


class ModuleStatus(StrEnum):
    """How a module stands after a step."""

    RUNNING = "running"
    """Working toward its goal, and it made progress within the last ``stuck_after`` steps."""
    SUCCEEDED = "succeeded"
    """Its goal proposition is true in this step's percept; the command is a stop."""
    BLOCKED = "blocked"
    """A closed (black) door bars the way and the robot waits in front of it; not stuck."""
    STUCK = "stuck"
    """No progress for ``stuck_after`` consecutive steps; it keeps acting, the planner decides."""


@dataclass(frozen=True, slots=True)
class Proposal:
    """The first half of a step: what the module's network chose, before arbitration."""

    module: str
    command: MotorCommand
    trace: StepTrace
    role: BehaviourRole | None
    goal_reached: bool
    progressed: bool


@dataclass(frozen=True, slots=True)
class ModuleStep:
    """The result of one module step.

    ``command`` is what the module asks of the wheels and gripper; ``trace`` is its
    network's selection record; ``status`` is documented on :class:`ModuleStatus`.
    ``behaviour`` is the chosen behaviour (``None`` when nothing was chosen or the goal
    was reached) and ``role`` that behaviour's role.
    """

    module: str
    command: MotorCommand
    trace: StepTrace
    status: ModuleStatus
    role: BehaviourRole | None

    @property
    def behaviour(self) -> str | None:
        """The behaviour the network chose this step, if any."""
        return self.trace.chosen


class BehaviourModule(ABC):
    """Base of the four modules: a network, its propositions, its memory, its stuck count.

    Subclasses build the :class:`NetworkDefinition` and implement :meth:`_observe`
    (update the small memory and compute every proposition from the percept),
    :meth:`_progressed` (did this step bring the goal closer?) and :meth:`_forget`
    (clear the memory).
    """

    name: str = ""
    """The registry name of the module (``go_to_room``, ``navigate``…)."""

    def __init__(
        self,
        definition: NetworkDefinition,
        *,
        engine_config: EngineConfig | None,
        stuck_after: int,
    ) -> None:
        if len(definition.goals) != 1:
            raise ValueError(
                f"module {self.name!r}: a module has exactly one goal, got {definition.goals}"
            )
        if stuck_after < 1:
            raise ValueError(f"module {self.name!r}: stuck_after must be >= 1, got {stuck_after}")
        self.definition = definition
        self.network = BehaviourNetwork(definition, engine_config)
        self.stuck_after = stuck_after
        self._behaviours: dict[str, Behaviour] = {b.name: b for b in definition.behaviours}
        self._steps_without_progress = 0

    def _rebuild(self, definition: NetworkDefinition) -> None:
        """Replace the network by ``definition``'s (same goal and engine config, no activation)."""
        self.definition = definition
        self.network = BehaviourNetwork(definition, self.network.config)
        self._behaviours = {b.name: b for b in definition.behaviours}

    @property
    def goal(self) -> str:
        """The module's one goal proposition."""
        return self.definition.goals[0]

    @property
    def steps_without_progress(self) -> int:
        """Consecutive steps (not counting waits at a closed door) without progress."""
        return self._steps_without_progress

    def reset(self) -> None:
        """Start afresh: no activation, empty memory, stuck count 0."""
        self.network.reset()
        self._steps_without_progress = 0
        self._forget()

    def step(self, percept: Percept) -> ModuleStep:
        """Run one control cycle on ``percept``; never blocks (see the module docstring)."""
        proposal = self.propose(percept)
        return self.conclude(proposal, blocked=proposal.role is BehaviourRole.WAIT)

    def propose(self, percept: Percept) -> Proposal:
        """Compute propositions, run the engine and the chosen behaviour's action; no status yet.

        The proposal carries the network's own choice even when the goal is already
        reached (a common module keeps helping after its own goal holds).  Every
        ``propose`` must be followed by exactly one :meth:`conclude`.
        """
        check_percept(percept)
        state = self._observe(percept)
        progressed = self._progressed(percept, state)
        trace = self.network.step(state)
        reached = state[self.goal]
        if trace.chosen is None:
            return Proposal(self.name, MotorCommand.stop(), trace, None, reached, progressed)
        behaviour = self._behaviours[trace.chosen]
        return Proposal(
            self.name, behaviour.action(percept), trace, behaviour.role, reached, progressed
        )

    def conclude(self, proposal: Proposal, *, blocked: bool, as_helper: bool = False) -> ModuleStep:
        """Update the stuck count and give the step its status.

        ``blocked`` says the robot spent this step waiting at a closed door (whichever
        module's behaviour did the waiting); such steps neither count toward STUCK nor
        reset the count.  When the goal is reached the step is a stop with status
        SUCCEEDED — unless ``as_helper``: a common module serving another module's goal
        keeps its own choice and is never SUCCEEDED.
        """
        if proposal.goal_reached and not as_helper:
            self._steps_without_progress = 0
            trace = replace(proposal.trace, chosen=None, reason=f"goal {self.goal!r} reached")
            return ModuleStep(
                proposal.module, MotorCommand.stop(), trace, ModuleStatus.SUCCEEDED, None
            )
        if blocked:
            status = ModuleStatus.BLOCKED
        else:
            if proposal.progressed:
                self._steps_without_progress = 0
            else:
                self._steps_without_progress += 1
            stuck = self._steps_without_progress >= self.stuck_after
            status = ModuleStatus.STUCK if stuck else ModuleStatus.RUNNING
        return ModuleStep(proposal.module, proposal.command, proposal.trace, status, proposal.role)

    @abstractmethod
    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        """Advance the memory by one step and return every proposition's truth."""

    @abstractmethod
    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        """Whether this step showed progress toward the goal (updates the progress memory)."""

    @abstractmethod
    def _forget(self) -> None:
        """Clear the module's memory (called by :meth:`reset`)."""


class _HasStuckAfter(Protocol):
    @property
    def stuck_after(self) -> int: ...


ConfigT = TypeVar("ConfigT", bound=_HasStuckAfter)


class ConfiguredModule(BehaviourModule, Generic[ConfigT]):
    """A module whose parameters are one config dataclass (``config_type()`` when none is
    given): it clears its memory, builds its network from the config with
    :meth:`_definition` and reports STUCK after ``config.stuck_after`` steps without
    progress."""

    config_type: type[ConfigT]
    """The config dataclass (its defaults are the module's tuned values)."""

    def __init__(
        self, *, config: ConfigT | None = None, engine_config: EngineConfig | None = None
    ) -> None:
        self.config: ConfigT = config if config is not None else self.config_type()
        self._forget()
        super().__init__(
            self._definition(), engine_config=engine_config, stuck_after=self.config.stuck_after
        )

    @abstractmethod
    def _definition(self) -> NetworkDefinition:
        """The module's network, from :attr:`config`."""
