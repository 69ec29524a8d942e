"""Counts calls into bestview_drake.io.meshes from outside it (bench/mesh_entries/count.sh).

Loaded by Python at start-up (this folder first on PYTHONPATH) in every process, the spawned
workers too; with $MESH_COUNT_FILE set it wraps every function of io/meshes.py and appends
"pid caller function" for each call from another module. Measurement only.
"""
import functools
import os
import sys
import types

_out = os.environ.get("MESH_COUNT_FILE")
if _out:
    import bestview_drake.io.meshes as _m

    def _wrap(name, fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            caller = sys._getframe(1).f_globals.get("__name__", "?")
            if caller != _m.__name__:
                with open(_out, "a") as f:
                    f.write(f"{os.getpid()} {caller} {name}\n")
            return fn(*args, **kwargs)
        return inner

    for _name, _value in list(vars(_m).items()):
        if isinstance(_value, types.FunctionType) and _value.__module__ == _m.__name__:
            setattr(_m, _name, _wrap(_name, _value))
