"""`bestview gui`: the thesis's GUI (section 6.1) in the browser, on Drake's Meshcat.

Set up a cell (the scene's pose, the view sphere's centre, radius and limits), see what each view
sees (the robot moved there by IK or the reason it cannot be, the frustum, the simulated scan, the
match with its score and pose error), see which candidate views are reachable, run a plan and step
through its ranked views, run the inspection against a truth file, and save the settings as a
scenario that every command reads.

    settings.py    the settings as plain values; the scenario overlay they make; save / load back
    controls.py    the sliders and buttons as data; slider values -> settings
    candidates.py  the planner's grid and its states (unchecked, reachable, unreachable, scored), colours
    session.py     one cell: the station (built once per cell), the reachability checker, the
                   matcher; one view's IK, scan and match
    jobs.py        plans and inspections in a background thread (the commands' own functions)
    page.py        the Meshcat wiring: controls, messages, drawings
    server.py      the control loop: poll at 10 Hz, recompute only what changed

The maths (settings, controls, candidates) is pure and tested without Meshcat; page.py is the only
module that calls Meshcat's drawing API, server.py the only one that ties them together.
"""
