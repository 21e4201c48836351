"""Figures of a run: trajectory (OpenCV map), module/behaviour timeline, location over time.

Charts use matplotlib's Agg backend (no display); maps come from the simulator's
OpenCV renderer.  Every function writes a PNG and returns its path; they may be called
from several threads (pyplot's state is not shared between two at once).
"""

from __future__ import annotations

import functools
import json
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import ParamSpec, TypeVar

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt

from app.experiments.runner import RunResult
from app.robot.render import render_png
from app.robot.sim import Simulator

PLACES = ("room1", "room2", "room3", "room4", "corridor")

P = ParamSpec("P")
R = TypeVar("R")
_DRAWING = threading.RLock()


def _one_at_a_time(fn: Callable[P, R]) -> Callable[P, R]:
    """Run ``fn`` holding the figures' lock (pyplot keeps global state)."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with _DRAWING:
            return fn(*args, **kwargs)

    return wrapper


def _segments(
    changes: Sequence[tuple[int, str | None]], end: int
) -> list[tuple[int, int, str | None]]:
    """(start, end, label) runs from (step, label) change points."""
    runs = []
    for i, (step, label) in enumerate(changes):
        stop = changes[i + 1][0] if i + 1 < len(changes) else end
        if stop > step:
            runs.append((step, stop, label))
    return runs


@_one_at_a_time
def timeline_png(result: RunResult, path: Path, *, title: str = "") -> Path:
    """Fig. 10: the chosen module (top) and behaviour (bottom) over steps."""
    end = result.total_steps
    modules = [(s, m) for s, m, _ in result.stats.modules]
    behaviours = [(s, f"{m}.{b}" if b else f"{m}.(stop)") for s, m, b in result.stats.modules]
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True, height_ratios=(1, 2.4))
    for ax, changes, label in ((axes[0], modules, "module"), (axes[1], behaviours, "behaviour")):
        bars: dict[str, list[tuple[int, int]]] = {}
        for start, stop, name in _segments(changes, end):
            if name is not None:
                bars.setdefault(name, []).append((start, stop - start))
        names = sorted(bars)
        for i, name in enumerate(names):  # one artist a row, however often it ran
            ax.broken_barh(bars[name], (i - 0.4, 0.8), color="#3b6ea8")
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.set_ylabel(label)
        ax.grid(axis="x", alpha=0.3)
    axes[1].set_xlabel("step")
    axes[0].set_title(title or "modules and behaviours over time")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_one_at_a_time
def locations_png(
    runs: Sequence[tuple[str, RunResult]], path: Path, *, title: str = "robot's location"
) -> Path:
    """Fig. 11b: the room the robot believes it is in, over steps, for one or more runs."""
    fig, axes = plt.subplots(len(runs), 1, figsize=(11, 2.4 * len(runs)), squeeze=False)
    for ax, (label, result) in zip(axes[:, 0], runs, strict=True):
        bars: dict[str, list[tuple[int, int]]] = {}
        for start, stop, place in _segments(result.stats.locations, result.total_steps):
            if place in PLACES:
                bars.setdefault(place, []).append((start, stop - start))
        for place, spans in bars.items():
            ax.broken_barh(spans, (PLACES.index(place) - 0.4, 0.8), color="#c2553a")
        ax.set_yticks(range(len(PLACES)), PLACES, fontsize=8)
        ax.set_xlim(0, max(r.total_steps for _, r in runs))
        ax.set_title(f"{label}: {result.total_steps} steps", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    axes[-1, 0].set_xlabel("step")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_one_at_a_time
def task_steps_png(without: RunResult, with_: RunResult, path: Path) -> Path:
    """Steps each task was worked on, without and with sequence adjustment (Fig. 11a)."""
    orders = [t.order for t in without.tasks]
    width = 0.38
    fig, ax = plt.subplots(figsize=(9, 3.6))
    xs = range(len(orders))
    ax.bar([x - width / 2 for x in xs], [t.steps for t in without.tasks], width, label="without")
    ax.bar([x + width / 2 for x in xs], [t.steps for t in with_.tasks], width, label="with")
    labels = [f"{t.order}: {t.from_room[-1]}→{t.to_room[-1]}" for t in without.tasks]
    ax.set_xticks(list(xs), labels, fontsize=8)
    ax.set_ylabel("steps")
    ax.set_title(
        f"steps per task: without {without.total_steps}, with {with_.total_steps} in total"
    )
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_one_at_a_time
def speed_png(
    runs: Sequence[tuple[str, Sequence[float]]], opens_at: int, path: Path, *, title: str = ""
) -> Path:
    """Fig. 12: mean |wheel speed| per step of each controller; the door opens at a line."""
    fig, axes = plt.subplots(len(runs), 1, figsize=(11, 2.2 * len(runs)), squeeze=False)
    longest = max(len(s) for _, s in runs)
    for ax, (label, speeds) in zip(axes[:, 0], runs, strict=True):
        ax.plot(range(1, len(speeds) + 1), speeds, lw=0.8, color="#3b6ea8")
        ax.axvline(opens_at, color="#c2553a", ls="--", lw=1)
        ax.set_xlim(0, longest)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("|wheel|")
        ax.set_title(f"{label}: {len(speeds)} steps, energy {sum(speeds) * 2:.0f}", fontsize=10)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("step (dashed: the door opens)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_one_at_a_time
def over_limit_png(ours: Sequence[float], paper: Sequence[float], path: Path) -> Path:
    """Generalisation: ours/limit per task set, optimise and paper mode (1 = the limit)."""
    xs = range(1, len(ours) + 1)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    # paper as large hollow squares under optimise's dots: both stay visible where equal
    ax.plot(xs, paper, "s--", lw=1, ms=9, mfc="none", color="#c2553a", label="paper")
    ax.plot(xs, ours, "o-", lw=1, ms=5, color="#3b6ea8", label="optimise")
    ax.axhline(1.0, color="black", lw=0.8)
    ax.axhline(1.05, color="grey", lw=0.8, ls=":")
    ax.set_xticks(list(xs))
    ax.set_xlabel("task set")
    ax.set_ylabel("steps / limit")
    ax.set_title("total steps over the exhaustive-order limit, per generated task set")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def trajectory_png(result: RunResult, path: Path) -> Path:
    """Fig. 9: the office with the robot's whole trail (OpenCV: no lock needed)."""
    return render_png(result.sim, path, trail=result.trail)


def map_png(sim: Simulator, path: Path) -> Path:
    """The office as ``sim`` left it, with the trail it keeps."""
    return render_png(sim, path)


def write_run(result: RunResult, out: Path, *, title: str = "") -> list[Path]:
    """``summary.json``, ``trajectory.png``, ``timeline.png`` and ``locations.png``."""
    out.mkdir(parents=True, exist_ok=True)
    summary = out / "summary.json"
    summary.write_text(json.dumps(result.summary(), indent=2) + "\n", encoding="utf-8")
    return [
        summary,
        trajectory_png(result, out / "trajectory.png"),
        timeline_png(result, out / "timeline.png", title=title),
        locations_png([(title or "run", result)], out / "locations.png"),
    ]
