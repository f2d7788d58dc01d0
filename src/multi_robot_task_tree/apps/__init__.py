"""Applications: what turns the library into running robots.

Argument parsing, parameter tables, journal files, processes and their lifetime live here, away from
the pure code in ``robot/`` and ``tree/``: the kinematic robot process, the team launcher, and the one
function that assembles a robot, which the ROS node and the benchmarks use as well.
"""
