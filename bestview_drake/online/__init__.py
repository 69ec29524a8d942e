"""The online inspection (thesis chapter 5): from the offline plan's views to a pass/fail verdict.

Modules, in the order of the pipeline:
    config          the `inspection` settings of a scenario (tolerances, OctoMap, OMPL, scan trajectory)
    truth           the truth file, for existing imports (moved to bestview_drake.twin)
    reader          the plan's views, best first, unreachable ones skipped
    twin            the names the inspection imports of the hardware seam (hardware.interfaces:
                    Robot, Camera) and of the twin that implements it (twin.sim.SimCell)
    occupancy       the OctoMap (octomap-python) and the merging of voxels into boxes
    mapping         the OctoMap along the scan trajectory, filtered to what the CAD does not explain
    planning_scene  Drake collision queries on the known cell plus the OctoMap's obstacles
    motion          OMPL joint-space planning (RRT-Connect) with shortcutting
    measure         one scan measured: registered on the fixture (or the base frame), the part
                    near its nominal pose, the covariances (perception/fixture.py's core)
    verdict         the deviations and their uncertainty, pass / fail / missing / undetermined, the JSON file
    sequence        the inspection loop over the views
    run             everything wired to a cell's Robot and Camera (the twin, a replay), with the output files
    manual_plan     a hand-made plan folder (tests, benchmarks)
    display         Meshcat drawings
"""
