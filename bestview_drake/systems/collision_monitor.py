"""A LeafSystem that checks every executed configuration against the geometry of the cell.

    station scene_graph.query ──► CollisionMonitor   (periodic, half a step after each configuration)

At each check it computes the exact signed distances of the unfiltered geometry pairs (Drake's
`ComputeSignedDistancePairwiseClosestPoints`, pairs within `report_distance_m`). A distance <= 0
of any pair (the robot against the cell, or against itself) is a contact: the monitor records it
and ends the simulation (`EventStatus.ReachedTermination`), as a robot's protective stop would.
The clearance it records is that between the robot and the cell (pairs with exactly one robot
geometry, when the robot's geometries are given; else all pairs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.systems.framework import Context, EventStatus, LeafSystem


@dataclass(frozen=True)
class MonitorLog:
    """What the monitor saw.

    Fields:
        checked: configurations checked.
        contacts: configurations in contact (signed distance <= 0).
        min_distance_m: the smallest robot-cell signed distance seen (inf if no pair came within
            the report distance).
        segment_min_distance_m: the same since the last `start_segment`.
        closest: names of that closest pair ("" if none).
        first_contact: names and distance of the first contact ("" if none).
    """

    checked: int = 0
    contacts: int = 0
    min_distance_m: float = math.inf
    segment_min_distance_m: float = math.inf
    closest: str = ""
    first_contact: str = ""


class CollisionMonitor(LeafSystem):
    """Checks the geometry every `period_s`, at offset period_s / 2.

    Args:
        period_s: the time between two checks (the player's step).
        report_distance_m: pairs farther apart than this are not computed.
        robot_ids: the robot's GeometryIds, to tell its clearance to the cell from its own
            pairs; None: all pairs count for the clearance.

    Ports: input `query` (QueryObject of the cell's scene graph).
    """

    def __init__(self, period_s: float, report_distance_m: float = 0.05, robot_ids=None):
        super().__init__()
        self._report = float(report_distance_m)
        self._robot = None if robot_ids is None else frozenset(robot_ids)
        self._query = self.DeclareAbstractInputPort("query", AbstractValue.Make(QueryObject()))
        self._state = self.DeclareAbstractState(AbstractValue.Make(MonitorLog()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, period_s / 2.0, self._check)

    def log(self, context: Context) -> MonitorLog:
        """The log in this system's context."""
        return context.get_abstract_state(self._state).get_value()

    def start_segment(self, context: Context) -> None:
        """Starts a new segment of the log (a new motion) in this system's context."""
        log = replace(self.log(context), segment_min_distance_m=math.inf)
        context.get_mutable_abstract_state(self._state).set_value(log)

    def _check(self, context: Context, state) -> EventStatus:
        query = self._query.Eval(context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=self._report)
        log = self.log(context)
        log = replace(log, checked=log.checked + 1)
        status = EventStatus.Succeeded()
        inspector = query.inspector()

        def names(pair) -> str:
            return f"{inspector.GetName(pair.id_A)} - {inspector.GetName(pair.id_B)}"

        cell = [p for p in pairs if self._robot is None or ((p.id_A in self._robot) != (p.id_B in self._robot))]
        if cell:
            pair = min(cell, key=lambda p: p.distance)
            distance = float(pair.distance)
            log = replace(log, segment_min_distance_m=min(log.segment_min_distance_m, distance))
            if distance < log.min_distance_m:
                log = replace(log, min_distance_m=distance, closest=names(pair))
        if pairs:
            pair = min(pairs, key=lambda p: p.distance)
            if pair.distance <= 0.0:
                contact = f"{names(pair)} at {1000.0 * pair.distance:.1f} mm"
                log = replace(log, contacts=log.contacts + 1, first_contact=log.first_contact or contact)
                status = EventStatus.ReachedTermination(self, f"contact: {contact}")
        state.get_mutable_abstract_state(self._state).set_value(log)
        return status
