"""Selection speed of the behaviour engines: reference (loops), the engine's numpy path and
the engine as the robot runs it (its list path for small weighted networks).

Runs the engines in the same process on the same random states, for each of the paper's
modules and for a random 200-behaviour network, and prints a table followed by one line
of JSON (the last line of stdout) with the figures and the ratios.

    .venv/bin/python bench/behaviour.py [--seed 7] [--quick]

``--delivery`` measures instead the controllers on the robot's own percepts: the
room2→room1 delivery of ``bench/worker.py`` (seed 1) is run once, every percept its module
sessions decided on is recorded, and the recording is replayed through fresh controllers
(process CPU, best of ``--rounds``); the last line of stdout is JSON.  Unlike random
states, these are the few sets of true propositions a network meets again and again.
"""

from __future__ import annotations

import argparse
import json
import random
import time
from collections.abc import Callable, Sequence
from typing import Any

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, NetworkDefinition
from app.behaviour.engine import BehaviourNetwork
from app.behaviour.reference import ReferenceNetwork
from app.behaviour.registry import MODULE_NAMES, create_module

State = dict[str, bool]


def random_states(definition: NetworkDefinition, count: int, rng: random.Random) -> list[State]:
    """``count`` random truth assignments over the network's propositions."""
    return [{p: rng.random() < 0.5 for p in definition.propositions} for _ in range(count)]


def random_network(behaviours: int, propositions: int, rng: random.Random) -> NetworkDefinition:
    """A random valid network: 3 preconditions, 2 adds, 1 delete per behaviour, 3 goals."""
    props = tuple(f"p{n}" for n in range(propositions))
    built = []
    for b in range(behaviours):
        pre = rng.sample(props, 3)
        add = rng.sample(props, 2)
        delete = [p for p in rng.sample(props, 2) if p not in add][:1]
        built.append(Behaviour(f"b{b}", tuple(pre), tuple(add), tuple(delete)))
    return NetworkDefinition("random", props, tuple(rng.sample(props, 3)), tuple(built))


def steps_per_second(step: Callable[[State], object], states: Sequence[State], steps: int) -> float:
    """Selection steps per second over ``steps`` steps cycling through ``states``."""
    for state in states[:10]:  # warm up
        step(state)
    start = time.perf_counter()
    for n in range(steps):
        step(states[n % len(states)])
    return steps / (time.perf_counter() - start)


def measure(
    name: str,
    definition: NetworkDefinition,
    config: EngineConfig,
    states: Sequence[State],
    ref_steps: int,
    vec_steps: int,
) -> dict[str, Any]:
    reference = ReferenceNetwork(definition, config)
    vectorised = BehaviourNetwork(definition, config, vectorised=True)
    engine = BehaviourNetwork(definition, config)
    ref = steps_per_second(reference.step, states, ref_steps)
    vec = steps_per_second(vectorised.step, states, vec_steps)
    run = steps_per_second(engine.step, states, vec_steps)
    return {
        "network": name,
        "variant": config.variant.value,
        "behaviours": len(definition.behaviours),
        "propositions": len(definition.propositions),
        "path": "vectorised" if engine.vectorised else "lists",
        "reference_steps_per_s": round(ref, 1),
        "vectorised_steps_per_s": round(vec, 1),
        "engine_steps_per_s": round(run, 1),
        "reference_us_per_step": round(1e6 / ref, 2),
        "vectorised_us_per_step": round(1e6 / vec, 2),
        "engine_us_per_step": round(1e6 / run, 2),
        "speedup": round(vec / ref, 2),
        "engine_speedup": round(run / ref, 2),
    }


def delivery_replay(rounds: int) -> None:
    """The controllers' CPU a step on the percepts of one delivery (see the docstring)."""
    import asyncio
    import logging

    from app.behaviour import create_controller
    from app.experiments.runner import run_scenario, tasks_from_pairs
    from app.robot import load_world
    from app.robot.driver import ModuleSession

    logging.disable(logging.INFO)
    recorded: list[tuple[int, str, dict[str, str], Any]] = []
    decide = ModuleSession.decide

    def recording(session: ModuleSession) -> Any:
        recorded.append((id(session), session.module, dict(session.params), session.sim.percept()))
        return decide(session)

    ModuleSession.decide = recording  # type: ignore[method-assign]
    try:
        asyncio.run(run_scenario(tasks_from_pairs([("room2", "room1")]), seed=1))
    finally:
        ModuleSession.decide = decide  # type: ignore[method-assign]
    colours = load_world().room_colours()
    best = float("inf")
    for _ in range(rounds):
        started = time.process_time()
        controllers: dict[int, Any] = {}
        for session, module, params, percept in recorded:
            controller = controllers.get(session)
            if controller is None:
                controller = create_controller(module, door_colours=colours, **params)
                controller.reset()
                controllers[session] = controller
            controller.step(percept)
        best = min(best, time.process_time() - started)
    per_step = best / len(recorded) * 1e6
    print(
        f"controllers on one delivery's percepts: {per_step:.1f} µs a step, {len(recorded)} steps"
    )
    print(
        json.dumps(
            {
                "bench": "behaviour_delivery",
                "steps": len(recorded),
                "rounds": rounds,
                "controller_us_per_step": round(per_step, 1),
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument(
        "--delivery", action="store_true", help="controllers on a delivery's percepts"
    )
    parser.add_argument("--rounds", type=int, default=20, help="replays of --delivery (best kept)")
    args = parser.parse_args()
    if args.delivery:
        delivery_replay(args.rounds)
        return
    rng = random.Random(args.seed)
    scale = 10 if args.quick else 1
    rows: list[dict[str, Any]] = []

    for name in MODULE_NAMES:
        params = {"room": "room1"} if name == "go_to_room" else {}
        definition = create_module(name, **params).definition
        states = random_states(definition, 256, rng)
        rows.append(
            measure(name, definition, EngineConfig(), states, 20000 // scale, 20000 // scale)
        )

    large = random_network(200, 120, rng)
    large_states = random_states(large, 32, rng)
    rows.append(
        measure("random-200", large, EngineConfig(), large_states, 60 // scale, 5000 // scale)
    )
    rows.append(
        measure("random-200", large, EngineConfig.maes(), large_states, 30 // scale, 5000 // scale)
    )

    header = (
        f"{'network':<16}{'variant':<10}{'B':>5}{'N':>5}"
        f"{'ref µs/step':>14}{'vec µs/step':>14}{'engine µs':>11}{'path':>12}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{row['network']:<16}{row['variant']:<10}{row['behaviours']:>5}{row['propositions']:>5}"
            f"{row['reference_us_per_step']:>14.1f}{row['vectorised_us_per_step']:>14.1f}"
            f"{row['engine_us_per_step']:>11.1f}{row['path']:>12}"
        )
    modules = [r for r in rows if r["network"] in MODULE_NAMES]
    worst_module = max(r["engine_us_per_step"] for r in modules)
    weighted_large = next(
        r for r in rows if r["network"] == "random-200" and r["variant"] == "weighted"
    )
    summary = {
        "seed": args.seed,
        "rows": rows,
        "large_network_speedup": weighted_large["speedup"],
        "worst_module_engine_us_per_step": worst_module,
        "targets_met": weighted_large["speedup"] >= 5.0 and worst_module < 100.0,
    }
    print(
        f"\nlarge-network speedup {weighted_large['speedup']}× (target ≥ 5×); "
        f"slowest module {worst_module} µs/step (target < 100 µs)"
    )
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
