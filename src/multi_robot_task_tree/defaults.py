"""The run defaults: one table that every entry point reads.

A run is started in several ways (``run_experiment``, the kinematic robot process, the ROS robot node
through the launch file, the team launcher, the controller built in a test), and each used to write its
defaults out again, so they drifted (the allocation rule was ``paper`` in one and ``lookahead`` in the
rest). Here each default is written once. Python entry points import :data:`RUN`; a launch file cannot
import Python, so its ``<arg default=...>`` values are held to this table by a test.

Ground floor: no import from the package, so every layer may read it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RunDefaults:
    """What a run uses unless told otherwise."""

    loop_hz: float = 20.0  # the robots' update loop, cycles per simulated second (the published rate)
    allocation: str = "lookahead"  # which free step a robot claims (robot/allocation.py MODES)
    traffic: str = "changes"  # peer traffic: on change, or "paper" (every node every cycle)
    on_silence: str = "takeover"  # what a silent teammate's claims become after the lease
    real_time_factor: float = 1.0  # simulated seconds per wall second
    robot_speed: float = 0.1  # m/s of simulated time, robots the motion model has no calibration for
    timeout_s: float = 120.0  # wall seconds after which a kinematic run is stopped
    host: str = "127.0.0.1"  # the address robots bind and reach each other at
    # Written out in run_experiment's flag, run_kinematic, the team launcher and the robot process's
    # parameter table (four places):
    log_level: str = "WARNING"  # the robot processes' log level
    # A pybullet run takes longer than a kinematic one (the sim, the vision service, rendering): the
    # launch file's timeout, run_pybullet's and the run monitor's ~timeout each wrote 300 out again.
    pybullet_timeout_s: float = 300.0  # wall seconds after which the run monitor stops a pybullet run


RUN = RunDefaults()
