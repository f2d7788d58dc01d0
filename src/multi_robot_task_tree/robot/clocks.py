"""The team clock: simulated seconds, the time the loop and every event run on.

In pybullet mode it is ``/clock`` (the ROS node's adapter); in kinematic mode every robot process of a
run computes the same one from a common start (:class:`ScaledClock`); tests pass a :class:`FakeClock`.
Wall time (``time.monotonic``) stays what protects against real processes and networks (the lease,
heartbeats, claim timeouts), so the controller takes both, separately.
"""

from __future__ import annotations

import time
from typing import Protocol


class TeamClock(Protocol):
    def now(self) -> float:
        """Simulated seconds."""

    def wall_for(self, team_s: float) -> float:
        """About how many wall seconds ``team_s`` of team time take from now (waking early is harmless)."""


class ScaledClock:
    """Simulated time that runs ``real_time_factor`` times as fast as the wall, from a common start.

    ``t0`` is a UNIX time, so separate processes that share it read the same team time.
    """

    def __init__(self, t0: float, real_time_factor: float = 1.0):
        if not real_time_factor > 0:
            raise ValueError(f"real_time_factor must be > 0, got {real_time_factor}")
        self.t0 = t0
        self.real_time_factor = real_time_factor

    def now(self) -> float:
        return (time.time() - self.t0) * self.real_time_factor

    def wall_for(self, team_s: float) -> float:
        return max(0.0, team_s) / self.real_time_factor


class FakeClock:
    """A clock that moves only when told to: for deterministic tests."""

    def __init__(self, t: float = 0.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

    def now(self) -> float:
        return self.t

    def wall_for(self, team_s: float) -> float:
        return max(0.0, team_s)

    def advance(self, seconds: float) -> None:
        self.t += seconds
