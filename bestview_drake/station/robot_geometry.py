"""The robot's geometries in a station: the arm's links, the flange and the camera housing.

The flange and the housing are welded to the end effector (`panda_link8`) but are not part of
the `panda` model instance, so "the robot" is the instance's bodies plus everything welded to
the end effector. What collides with the cell, what the OctoMap must not see (the camera seeing
the arm) and what a motion must keep clear are all these bodies' proximity geometries.
"""

from __future__ import annotations

from pydrake.geometry import Role

from bestview_drake.station.panda import END_EFFECTOR_LINK


def robot_bodies(plant) -> list:
    """The bodies of the `panda` model instance and those welded to the end effector, in the
    plant's order."""
    panda = plant.GetModelInstanceByName("panda")
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(panda)]
    return bodies + list(plant.GetBodiesWeldedTo(plant.GetBodyByName(END_EFFECTOR_LINK)))


def robot_geometry_ids(plant, inspector) -> list:
    """The proximity GeometryIds of `robot_bodies`.

    Args:
        plant: the station's MultibodyPlant (finalized).
        inspector: its SceneGraph's inspector (`model_inspector()` or a query object's
            `inspector()`).
    """
    return list(inspector.GetGeometryIds(plant.CollectRegisteredGeometries(robot_bodies(plant)), Role.kProximity))
