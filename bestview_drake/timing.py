"""Stage timing: steps run in order, each one's wall time measured on its own.

The offline run pulls a view's stages (render, D400 effects, cloud, match) one after the other,
in its own diagram (`systems.view_controller`) and in a worker's (`offline.view_pipeline`), so that
each stage's time is its own: Drake caches each output, and a later stage reuses the earlier
ones' results.
"""

from __future__ import annotations

import time
from typing import Callable, Iterable


def timed_stages(stages: Iterable[tuple[str, Callable[[], object]]]) -> tuple[object, dict[str, float]]:
    """Runs the (name, function) stages in order: (the last one's value, {name: wall time, s})."""
    value, times = None, {}
    for name, run in stages:
        start = time.perf_counter()
        value = run()
        times[name] = time.perf_counter() - start
    return value, times
