"""Reachability answers kept on disk, keyed by everything that decides them.

A reachability check (planning/reachability.py) is a deterministic function of the cell (scene,
part and extra models: their files' contents and poses), the robot (base pose, home joints, the
sensor mounting X_ES), the check's settings and the scenario seed, and of the target pose X_WS.
So its answers can be reused across runs: `bestview plan` run twice on one scenario (another
method, another seed of the optimizer, another cost function) checks each candidate once.

The file is `<cache>/reachability/<key>.json`, the key a SHA-256 of the scenario's sections that
decide reachability (as YAML) and of the content of every file they name, plus
`ALGORITHM_VERSION` (bump it when the check changes what it answers). An entry is keyed by the
target pose rounded to 1e-6 (the key of the check's seeded restarts). Files are written
atomically; two runs that add to one file at once keep the later one's entries.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.planning.reachability import Reachability

_log = logging.getLogger(__name__)

#: Bump when the reachability check's answers change for the same inputs.
ALGORITHM_VERSION = 1


def pose_key(X_WS: RigidTransform) -> str:
    """The entry key of a target pose: its translation and rotation rounded to 1e-6."""
    values = np.round(np.concatenate([X_WS.translation(), X_WS.rotation().matrix().ravel()]), 6) + 0.0
    return hashlib.sha1(values.tobytes()).hexdigest()


def scenario_key(scenario) -> str:
    """The SHA-256 (hex) of what decides a scenario's reachability answers."""
    from pydrake.common.yaml import yaml_dump_typed

    digest = hashlib.sha256(f"reachability v{ALGORITHM_VERSION}\n".encode())
    for section in (scenario.scene, scenario.part, scenario.robot, scenario.sensor, scenario.reachability):
        digest.update(yaml_dump_typed(section).encode())
    for extra in scenario.extra_models:
        digest.update(yaml_dump_typed(extra).encode())
    digest.update(f"seed {scenario.seed}\n".encode())
    files = [scenario.scene.file, scenario.scene.collision_file, scenario.part.file,
             scenario.sensor.calibration_file, *(extra.file for extra in scenario.extra_models)]
    for name in files:
        if name and Path(name).is_file():
            digest.update(hashlib.sha256(Path(name).read_bytes()).digest())
    return digest.hexdigest()


class ReachabilityCache:
    """A dictionary of reachability answers by target pose, loaded from and saved to one file.

    Args:
        path: the JSON file (None: memory only, nothing saved).
    """

    def __init__(self, path: Path | None):
        self.path = path
        self._answers: dict[str, Reachability] = {}
        self._added = 0
        self.hits = 0
        if path is not None and path.is_file():
            try:
                self._answers = {k: _from_json(v) for k, v in json.loads(path.read_text()).items()}
            except (ValueError, KeyError, TypeError) as e:  # a damaged cache is recomputed, not trusted
                _log.warning("ignoring the damaged reachability cache %s (%s)", path, e)
                self._answers = {}

    def __len__(self) -> int:
        return len(self._answers)

    def get(self, X_WS: RigidTransform) -> Reachability | None:
        """The stored answer for X_WS, or None."""
        answer = self._answers.get(pose_key(X_WS))
        if answer is not None:
            self.hits += 1
        return answer

    def put(self, X_WS: RigidTransform, answer: Reachability) -> None:
        """Stores an answer."""
        key = pose_key(X_WS)
        if key not in self._answers:
            self._added += 1
        self._answers[key] = answer

    def save(self) -> None:
        """Writes the file (atomically) if answers were added since it was loaded."""
        if self.path is None or self._added == 0:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Merge with what another run may have written meanwhile.
        merged = {}
        if self.path.is_file():
            try:
                merged = json.loads(self.path.read_text())
            except ValueError:
                merged = {}
        merged.update({k: _to_json(v) for k, v in self._answers.items()})
        write_text_atomic(self.path, json.dumps(merged, separators=(",", ":")))
        self._added = 0


def cache_for(scenario, cache_dir: Path | None) -> ReachabilityCache:
    """The cache file of a scenario under cache_dir (None: the station's default cache folder)."""
    from bestview_drake.station.panda import default_cache_dir

    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return ReachabilityCache(folder / "reachability" / f"{scenario_key(scenario)}.json")


def _to_json(answer: Reachability) -> list:
    q = None if answer.q is None else [float(x) for x in answer.q]
    return [answer.reachable, answer.reason, q, answer.position_error_m, answer.orientation_error_deg,
            answer.min_distance_m, answer.solves, answer.time_s]


def _from_json(row: list) -> Reachability:
    reachable, reason, q, position, orientation, distance, solves, time_s = row
    return Reachability(bool(reachable), str(reason), None if q is None else np.array(q, dtype=float),
                        float(position), float(orientation), float(distance), int(solves), float(time_s))
