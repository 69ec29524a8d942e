"""Objects that must be destroyed on the thread that made them: Drake's Meshcat and the diagrams
that hold one or a VTK/EGL render engine.

Drake's Meshcat asserts in its destructor that it runs on the thread that constructed it and
aborts the process otherwise (`meshcat.cc`, `~Impl(): IsThread(main_thread_id_)`); a render
engine freed on another thread cannot make its EGL context current ("Unable to eglMakeCurrent").
A pydrake Diagram with Python LeafSystems lives in a reference cycle, so it is freed by Python's
cycle collector, and that runs on whichever thread happens to allocate: a ProcessPoolExecutor's
manager thread, a thread pool's worker, the GUI's loop, Ray's threads. A Diagram that holds a
Meshcat (through a MeshcatVisualizer) then takes the Meshcat with it, off its thread.

`owned(obj)` keeps a strong reference to `obj` for the thread that calls it, so no collection on
another thread can free it; `collect_here()`, called on that thread, frees those of its objects
that nothing else holds any more, there and then: it turns the strong references into weak ones,
runs the collector with automatic collection paused (no other thread collects in between), and
takes back the survivors. The package calls it where it makes a new Meshcat, where it makes a
station once the thread registered `STATION_BATCH` objects since the last time (a full
collection is not free), at the end of every command, and at exit.
"""

from __future__ import annotations

import atexit
import gc
import logging
import threading
import weakref
from typing import TypeVar

_log = logging.getLogger(__name__)

T = TypeVar("T")

#: thread ident -> the strong references that thread owns. Module state by necessity: the owner
#: is the thread, and the references must outlive every caller's frame.
_OWNED: dict[int, list[object]] = {}
_SURVIVORS: dict[int, int] = {}  # thread ident -> objects alive after its last collection
_LOCK = threading.Lock()

#: make_station collects once the thread registered this many objects since its last collection.
STATION_BATCH = 8


def owned(obj: T) -> T:
    """Registers `obj` with the calling thread, which alone frees it (`collect_here`); returns it.

    Raises:
        TypeError: `obj` takes no weak reference (collect_here could not tell when it is free).
    """
    weakref.ref(obj)
    with _LOCK:
        _OWNED.setdefault(threading.get_ident(), []).append(obj)
    return obj


def owned_count() -> int:
    """How many objects the calling thread holds (for tests and logging)."""
    with _LOCK:
        return len(_OWNED.get(threading.get_ident(), []))


def collect_here(new_since_last: int = 0) -> int:
    """Frees, on this thread, the objects it registered that nothing else references; returns how
    many were freed. Does nothing while fewer than `new_since_last` objects were registered since
    the thread's last collection (a full collection costs 0.1-0.7 s once Drake and Open3D are
    loaded)."""
    ident = threading.get_ident()
    with _LOCK:
        count = len(_OWNED.get(ident, []))
        if count == 0 or count - _SURVIVORS.get(ident, 0) < new_since_last:
            return 0
        mine = _OWNED.pop(ident)
    was_enabled = gc.isenabled()
    gc.disable()  # no automatic collection on another thread while only weak references hold them
    try:
        weak = [weakref.ref(obj) for obj in mine]
        del mine
        gc.collect()
        alive = [obj for obj in (ref() for ref in weak) if obj is not None]
    finally:
        if was_enabled:
            gc.enable()
    freed = len(weak) - len(alive)
    with _LOCK:
        if alive:
            _OWNED.setdefault(ident, []).extend(alive)
        _SURVIVORS[ident] = len(alive)
    return freed


def _collect_at_exit() -> None:
    """At exit (on the main thread): free the main thread's dead objects before the interpreter
    tears its modules down. What is left (still in use, or another thread's) gets one reference
    that is never given back, so interpreter shutdown does not free it (off its thread, or with
    Drake half torn down)."""
    import ctypes

    collect_here()
    with _LOCK:
        left = [obj for objs in _OWNED.values() for obj in objs]
    for obj in left:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))
    if left:
        _log.debug("%d objects left to the process's end", len(left))


atexit.register(_collect_at_exit)
