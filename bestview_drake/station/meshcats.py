"""Meshcat servers, made in one place so that each is freed on the thread that made it
(`bestview_drake.lifetimes`: Drake aborts otherwise)."""

from __future__ import annotations

from pydrake.geometry import Meshcat, MeshcatParams

from bestview_drake.lifetimes import collect_here, owned


def open_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server on `port` (None: the first free one from 7000; 0: any free port), owned by
    the calling thread: it is freed by that thread's `collect_here()` once nothing uses it."""
    collect_here()
    params = MeshcatParams()
    if port is not None:
        params.port = port
    return owned(Meshcat(params))
