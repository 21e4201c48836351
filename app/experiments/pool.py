"""Where an experiment's independent runs go: this process, one after another, or a pool.

The runs of an experiment do not depend on each other — each has its own simulator,
seeded, and its own temporary SQLite database copied from a template or from a warm
database — so they can run in separate processes with the same results, file for file.
:class:`Runs` hands out futures: with one worker every run happens at once, in this
process and in the order asked (a future that is already done); with more, the runs go
to a pool of that many processes (started fresh, ``spawn``: no lock of this process is
inherited half-held), and the caller asks for the results when it needs them.

The number of workers: ``--workers`` of ``errand experiment``, else
``ERRAND_EXPERIMENT_WORKERS``, else the number of CPUs.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from app.core.config import PlannerMode
from app.experiments.limit import NOISE_SEEDS, TravelTable, cached_travel
from app.experiments.reactive import ReactiveRun, run_reactive
from app.experiments.runner import (
    DoorEvent,
    Estimates,
    RunResult,
    Scenario,
    run_scenario,
    scratch_folder,
    template_database,
    use_scratch_folder,
    warm_database,
)
from app.robot.sim import Pose, Simulator
from app.robot.world import World

WORKERS_ENV = "ERRAND_EXPERIMENT_WORKERS"

T = TypeVar("T")
Observer = Callable[[Simulator, int], None]


def default_workers() -> int:
    """``ERRAND_EXPERIMENT_WORKERS`` if set (a positive integer), else the CPU count."""
    raw = os.environ.get(WORKERS_ENV, "").strip()
    if not raw:
        return max(1, os.cpu_count() or 1)
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"{WORKERS_ENV}: {raw!r} is not a whole number") from None
    if value < 1:
        raise ValueError(f"{WORKERS_ENV}: must be at least 1 (got {value})")
    return value


# The functions a pool process runs (module level, so that they can be sent to it).


def _scenario(
    scenario: Scenario, seed: int, mode: PlannerMode, world: World, kw: dict[str, Any]
) -> tuple[RunResult, Observer | None]:
    result = asyncio.run(run_scenario(scenario, seed=seed, mode=mode, world=world, **kw))
    return result, kw.get("observe")


def _reactive(
    world: World,
    seed: int,
    start: str | Pose,
    from_room: str,
    to_room: str,
    doors: Sequence[DoorEvent],
    observe: Observer,
) -> tuple[ReactiveRun, Observer]:
    run = run_reactive(
        world,
        seed=seed,
        start=start,
        from_room=from_room,
        to_room=to_room,
        doors=doors,
        observe=observe,
    )
    return run, observe


def _start(parent: Path, template: Path) -> None:
    use_scratch_folder(parent, template)


def _warm(world: World, seed: int) -> Path:
    return asyncio.run(warm_database(world, seed))


def _travel(world: World, seed: int, samples: int) -> TravelTable:
    return cached_travel(world, seed, samples=samples)


def _done(fn: Callable[..., T], *args: Any) -> Future[T]:
    future: Future[T] = Future()
    try:
        future.set_result(fn(*args))
    except BaseException as exc:  # handed to whoever asks for the result
        future.set_exception(exc)
    return future


class Runs:
    """Runs of experiments in this process (``workers`` 1) or in a pool of processes."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = default_workers() if workers is None else workers
        if self.workers < 1:
            raise ValueError(f"workers must be at least 1 (got {self.workers})")
        self._pool: Executor | None = None
        self._lock = threading.Lock()
        self._warm: dict[tuple[int, int], Future[Path]] = {}
        self._travel: dict[tuple[int, int, int], Future[TravelTable]] = {}

    @property
    def parallel(self) -> bool:
        return self.workers > 1

    def __enter__(self) -> Runs:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(cancel=exc_type is not None)

    def close(self, *, cancel: bool = False) -> None:
        """Wait for the pool's processes to end (``cancel``: drop the runs not started)."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=cancel)

    def _submit(self, fn: Callable[..., T], *args: Any) -> Future[T]:
        if not self.parallel:
            return _done(fn, *args)
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    self.workers,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_start,
                    initargs=(scratch_folder(), asyncio.run(template_database())),
                )
            return self._pool.submit(fn, *args)

    def scenario(
        self,
        scenario: Scenario,
        seed: int,
        mode: PlannerMode = PlannerMode.OPTIMISE,
        *,
        world: World,
        **kw: Any,
    ) -> Future[tuple[RunResult, Observer | None]]:
        """:func:`run_scenario`; the result with the ``observe`` that watched it.

        In a pool the observer runs in the other process: the one handed back is its
        copy after the run (in this process, the same object).
        """
        return self._submit(_scenario, scenario, seed, mode, world, kw)

    def reactive(
        self,
        world: World,
        *,
        seed: int,
        start: str | Pose,
        from_room: str,
        to_room: str,
        doors: Sequence[DoorEvent],
        observe: Observer,
    ) -> Future[tuple[ReactiveRun, Observer]]:
        """:func:`run_reactive`, with its observer after the run (see :meth:`scenario`)."""
        return self._submit(_reactive, world, seed, start, from_room, to_room, doors, observe)

    def start_database(self, world: World, seed: int, estimates: Estimates | str) -> Path | None:
        """The database measured runs start on: a warm one (made once), or None (fresh)."""
        if Estimates(estimates) is not Estimates.WARM:
            return None
        return self.warm(world, seed).result()

    def warm(self, world: World, seed: int) -> Future[Path]:
        """:func:`warm_database` for ``world`` and ``seed``, made once for these runs."""
        key = (id(world), seed)
        with self._lock:
            hit = self._warm.get(key)
        if hit is None:
            hit = self._submit(_warm, world, seed)
            with self._lock:
                hit = self._warm.setdefault(key, hit)
        return hit

    def travel(self, world: World, seed: int, samples: int = NOISE_SEEDS) -> Future[TravelTable]:
        """:func:`cached_travel` for ``world`` and ``seed``, measured once for these runs."""
        key = (id(world), seed, samples)
        with self._lock:
            hit = self._travel.get(key)
        if hit is None:
            hit = self._submit(_travel, world, seed, samples)
            with self._lock:
                hit = self._travel.setdefault(key, hit)
        return hit
