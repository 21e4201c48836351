"""How the active specific module and the common modules share the wheels each step.

Every step the controller runs **every** network — the specific module's and the
common ones' — so each selects its behaviour by Eq (1)–(2) and the threshold rule, and
every activation is in the trace.  It then lets exactly one module's chosen behaviour
act, by a fixed priority over the *roles* of the chosen behaviours (subsumption over
the networks' own selections; no action is ever chosen outside an engine):

1. the specific module's goal is reached → stop, status SUCCEEDED;
2. a *safety* module (avoid obstacles) chose a behaviour — its behaviours are only
   executable when an IR reading is past its threshold → it acts;
3. the specific module chose an ordinary (ACT) or waiting (WAIT) behaviour → it acts;
4. the specific module has only a blind search (EXPLORE) or nothing: a *fallback*
   module (navigate) that chose a behaviour acts — it cruises and scans the corridor,
   or leaves a wrong room, until the target door comes into view;
5. otherwise the specific module's own search acts; with nothing at all, stop.

The status is the specific module's: SUCCEEDED, STUCK (no progress for its
``stuck_after`` steps) or RUNNING — or BLOCKED whenever the behaviour that acted was a
WAIT one (waiting at a closed door), from whichever module; blocked steps do not count
toward STUCK.  The command carries the specific module's ``door_request`` (the
doorway it wants to pass) whichever module's behaviour drives, or else the acting one's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from app.behaviour.definition import BehaviourRole
from app.behaviour.module import BehaviourModule, ModuleStatus, ModuleStep, Proposal
from app.behaviour.trace import StepTrace
from app.core.percept import MotorCommand, Percept


@dataclass(frozen=True, slots=True)
class ControlStep:
    """The result of one control cycle.

    * ``command`` — what to send to the robot this step;
    * ``status`` — the specific module's status (see :class:`ModuleStatus`);
    * ``module`` / ``behaviour`` — the module whose behaviour acted and that behaviour
      (``behaviour`` is ``None`` when the robot was stopped because the goal was reached
      or nothing was executable): the paper's Fig. 10 module and behaviour sequences;
    * ``reason`` — why that module acted, in one sentence;
    * ``steps`` — every module's own step (command, trace, status), by module name,
      the specific module first.
    """

    command: MotorCommand
    status: ModuleStatus
    module: str
    behaviour: str | None
    reason: str
    steps: Mapping[str, ModuleStep]

    @property
    def trace(self) -> StepTrace:
        """The selection trace of the module that acted."""
        return self.steps[self.module].trace


class ModuleController:
    """Runs one specific module with its common helpers.

    Lifecycle: construct with the modules; :meth:`reset` before starting (resets them
    all); :meth:`step` once per control cycle, which never blocks.  Module names must
    be unique.
    """

    def __init__(
        self,
        specific: BehaviourModule,
        *,
        safety: Sequence[BehaviourModule] = (),
        fallback: Sequence[BehaviourModule] = (),
    ) -> None:
        self.specific = specific
        self.safety = tuple(safety)
        self.fallback = tuple(fallback)
        names = [m.name for m in self.modules]
        if len(set(names)) != len(names):
            raise ValueError(f"a controller's modules need distinct names, got {names}")

    @property
    def modules(self) -> tuple[BehaviourModule, ...]:
        """All modules, the specific one first."""
        return (self.specific, *self.safety, *self.fallback)

    def reset(self) -> None:
        """Reset every module (activation, memory, stuck count)."""
        for module in self.modules:
            module.reset()

    def step(self, percept: Percept) -> ControlStep:
        """One control cycle: run every network on ``percept`` and arbitrate (module docstring)."""
        proposals = {module.name: module.propose(percept) for module in self.modules}
        own = proposals[self.specific.name]
        acting, reason = self._arbitrate(own, proposals)
        blocked = acting.role is BehaviourRole.WAIT
        steps: dict[str, ModuleStep] = {}
        for module in self.modules:
            proposal = proposals[module.name]
            if module is self.specific:
                steps[module.name] = module.conclude(proposal, blocked=blocked)
            else:
                waited = proposal.role is BehaviourRole.WAIT
                steps[module.name] = module.conclude(proposal, blocked=waited, as_helper=True)
        acted = steps[acting.module]
        command = acted.command
        request = steps[self.specific.name].command.door_request or command.door_request
        if command.door_request != request:
            # The doorway asked for is the specific module's, whichever module drives.
            command = replace(command, door_request=request)
        return ControlStep(
            command=command,
            status=steps[self.specific.name].status,
            module=acting.module,
            behaviour=acted.behaviour,
            reason=reason,
            steps=steps,
        )

    def _arbitrate(self, own: Proposal, proposals: Mapping[str, Proposal]) -> tuple[Proposal, str]:
        if own.goal_reached:
            return own, f"{own.module}: goal {self.specific.goal!r} reached"
        for module in self.safety:
            proposal = proposals[module.name]
            if proposal.trace.chosen is not None:
                why = ", ".join(proposal.trace.true_propositions)
                return proposal, f"{module.name} takes over: {proposal.trace.chosen} ({why})"
        if own.role in (BehaviourRole.ACT, BehaviourRole.WAIT):
            return own, f"{own.module} acts: {own.trace.chosen}"
        for module in self.fallback:
            proposal = proposals[module.name]
            if proposal.trace.chosen is not None:
                searching = own.trace.chosen or "nothing executable"
                return proposal, f"{module.name} acts while {own.module} has only {searching}"
        if own.trace.chosen is not None:
            return own, f"{own.module} searches: {own.trace.chosen}"
        return own, f"no module has an executable behaviour; {own.module} stops"
