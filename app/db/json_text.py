"""The JSON text of the SQLite engines' JSON columns, a simulator snapshot's trail
written from the text of its points the last snapshots already wrote.

A one-robot snapshot (:meth:`app.robot.sim.Simulator.snapshot`) is some 22 KB, 20 KB of
it the robot's last 500 positions (``"trail"``: ``[x, y]`` pairs of floats), and
writing a float's shortest text is most of what ``json.dumps`` spends on it: about
1.3 ms a snapshot on an idle machine, and every report writes one.  Between two reports
most of the trail is the same points, so :func:`dumps` keeps the text of the points it
wrote and writes only the new ones (``repr`` of each float, as ``json.dumps`` does).
Everything else goes to ``json.dumps`` as it is; ``json.loads`` of the text equals
``json.loads(json.dumps(value))`` (only the trail's place among the keys differs).
"""

from __future__ import annotations

import json
import math
from typing import Any

_KEPT = 4096
"""Most points whose text is kept (a few robots' trails); past it the store starts again."""
_points: dict[tuple[float, float], str] = {}


def _point_text(point: Any) -> str | None:
    """``[x, y]`` as ``json.dumps`` writes it, or None for anything but two finite,
    non-zero floats (zero: ``0.0 == -0.0`` would share a text; others are rare)."""
    if type(point) is not list or len(point) != 2:
        return None
    x, y = point
    if type(x) is not float or type(y) is not float:
        return None
    key = (x, y)
    text = _points.get(key)
    if text is None:
        if not (x and y and math.isfinite(x) and math.isfinite(y)):
            return None
        if len(_points) >= _KEPT:
            _points.clear()
        text = _points[key] = f"[{x!r}, {y!r}]"
    return text


def dumps(value: Any) -> str:
    """``json.dumps(value)``'s meaning, faster for a dict with a ``"trail"`` of points."""
    trail = value.get("trail") if type(value) is dict else None
    if type(trail) is not list or not trail:
        return json.dumps(value)
    texts = []
    for point in trail:
        text = _point_text(point)
        if text is None:
            return json.dumps(value)
        texts.append(text)
    rest = json.dumps({k: v for k, v in value.items() if k != "trail"})
    points = ", ".join(texts)
    return f'{rest[:-1]}, "trail": [{points}]}}' if rest != "{}" else f'{{"trail": [{points}]}}'
