"""Planning on the station's plant.

    ik.py                  the one IK program: the sensor frame at X_WS (tolerances, joint limits,
                           minimum distance, SNOPT's iteration cap)
    reachability.py        whether a sensor pose is reachable, and why not
    reachability_cache.py  reachability answers kept across runs
    motion_time.py         the time between views: joint paths timed under the arm's limits (ruckig)
    cycle_time.py          a route's cycle: each view's motion, settle, capture, match, and the total
    assembly_plan.py       an assembly's plan: the set cover of verdict-grade views, their route and
                           cycle; the naive baseline
"""
