"""Operators' metrics in Prometheus' text format (through the official client library).

One :class:`Metrics` per process, in its own registry (so test apps never share one).
What the process sees as it runs is recorded as it happens: HTTP request latency by
route, the planner's decision time, each robot's state and the simulator's real-time
factor (from telemetry).  What the database knows (deliveries by final state, the
on-time ratio, the queue's depth by status) is read when ``/metrics`` is scraped:
:meth:`Metrics.set_queue_figures`.
"""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable, Mapping
from functools import wraps
from typing import Any, ParamSpec, TypeVar

from prometheus_client import CollectorRegistry, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from app.core.robot_state import RobotStatus
from app.core.telemetry import RobotTelemetry

CONTENT_TYPE = CONTENT_TYPE_LATEST
FINAL_STATES = ("done", "failed", "cancelled")
OPEN_STATES = ("queued", "waiting", "needs_input", "active")

P = ParamSpec("P")
R = TypeVar("R")


class Metrics:
    """The metrics of one process (see the module docstring)."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.http_latency = Histogram(
            "errand_http_request_duration_seconds",
            "HTTP request latency by route template, method and status class",
            ["route", "method", "status"],
            buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10),
            registry=r,
        )
        self.planner_decision = Histogram(
            "errand_planner_decision_seconds",
            "Time the planner takes to answer a robot (claim: what next; report: a check event)",
            ["call"],
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5),
            registry=r,
        )
        self.deliveries = Gauge(
            "errand_deliveries_finished",
            "Finished deliveries in the database, by final state",
            ["state"],
            registry=r,
        )
        self.on_time = Gauge(
            "errand_deliveries_on_time_ratio",
            "Share of delivered (done) deliveries that arrived by their deadline (NaN: none yet)",
            registry=r,
        )
        self.queue_depth = Gauge(
            "errand_queue_depth", "Open deliveries by status", ["status"], registry=r
        )
        self.robot_state = Gauge(
            "errand_robot_state",
            "1 for each robot's current status, 0 for the others",
            ["robot", "status"],
            registry=r,
        )
        self.real_time_factor = Gauge(
            "errand_simulator_real_time_factor",
            "Simulated seconds per wall second of each robot (1 = real time), over the last "
            "telemetry interval",
            ["robot"],
            registry=r,
        )
        self._last_step: dict[str, tuple[int, float]] = {}

    def observe_request(self, route: str, method: str, status: int, seconds: float) -> None:
        """One HTTP request answered (``route`` is the template, e.g. ``/api/deliveries/{id}``)."""
        self.http_latency.labels(route, method, f"{status // 100}xx").observe(seconds)

    def observe_telemetry(self, t: RobotTelemetry, step_s: float) -> None:
        """A robot's telemetry record: its state, and the real-time factor since the last."""
        for status in RobotStatus:
            self.robot_state.labels(t.robot_id, status.value).set(1 if t.status is status else 0)
        now = time.monotonic()
        last = self._last_step.get(t.robot_id)
        self._last_step[t.robot_id] = (t.step, now)
        # Only while the simulator advances: an idle robot's steps stand still, and its
        # factor stays what it was when it last ran rather than dropping to 0.
        if last is not None and now > last[1] and t.step > last[0]:
            self.real_time_factor.labels(t.robot_id).set(
                (t.step - last[0]) * step_s / (now - last[1])
            )

    def set_queue_figures(
        self, by_status: Mapping[str, int], delivered: int, delivered_on_time: int
    ) -> None:
        """What the database says now (called when ``/metrics`` is scraped)."""
        for state in FINAL_STATES:
            self.deliveries.labels(state).set(by_status.get(state, 0))
        for state in OPEN_STATES:
            self.queue_depth.labels(state).set(by_status.get(state, 0))
        self.on_time.set(delivered_on_time / delivered if delivered else float("nan"))

    def timed(self, call: str, fn: Callable[P, Awaitable[R]]) -> Callable[P, Awaitable[R]]:
        """``fn`` (a coroutine function) whose every call is timed as planner ``call``."""
        histogram = self.planner_decision.labels(call)

        @wraps(fn)
        async def timed_call(*args: P.args, **kwargs: P.kwargs) -> R:
            started = time.perf_counter()
            try:
                return await fn(*args, **kwargs)
            finally:
                histogram.observe(time.perf_counter() - started)

        return timed_call

    def render(self) -> bytes:
        """The text exposition of every metric."""
        return generate_latest(self.registry)


def time_planner(metrics: Metrics, service: Any) -> None:
    """Time the robots' calls into the planner (``claim``, ``report``) on ``service``."""
    for call in ("claim", "report"):
        setattr(service, call, metrics.timed(call, getattr(service, call)))


__all__ = ["CONTENT_TYPE", "Metrics", "time_planner"]
