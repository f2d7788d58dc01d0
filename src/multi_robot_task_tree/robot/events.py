"""Events: the one record of what a robot did and heard.

Every fact that analysis, monitors and a restarting robot need about a run is an :class:`Event` that
the controller emits as it happens: a claim it made, a grant it gave, a step it started or finished, a
teammate it presumed gone. The journal file, the ROS events topic, the run monitor's table and
``analyze_bag`` all carry or read these records and nothing else, so there is one source of truth for
who did what, when (executions are derived from events, in :mod:`multi_robot_task_tree.analysis.executions`).

Times are the team clock (simulated seconds): ``/clock`` in pybullet mode, the kinematic clock in
kinematic mode. A record is frozen: it states what happened and is never edited afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Protocol

from ..errors import InputError

if TYPE_CHECKING:
    from ..tree.nodes import Behaviour


class EventKind(StrEnum):
    BEGIN = "begin"  # the robot joined the run (team formed) and may take work
    CLAIM = "claim"  # it asked its teammates for a leaf (claim id)
    GRANT = "grant"  # it granted a teammate's claim (peer = the claimant)
    DENY = "deny"  # it denied a teammate's claim (peer, reason)
    LOST = "lost"  # its own claim was given up (reason: outbid, denied, timed out, done elsewhere)
    START = "start"  # it won the claim, took the work mutex and started the behaviour
    DONE = "done"  # the behaviour succeeded (written before teammates hear of it)
    FAILED = "failed"  # the behaviour failed (reason)
    INTERRUPTED = "interrupted"  # the robot stopped with the behaviour under way
    PEER_DONE = "peer_done"  # a teammate's 'done' for a leaf was accepted (peer)
    PEER_DONE_REFUSED = "peer_done_refused"  # a teammate's 'done' the world contradicts (peer, reason)
    PEER_GONE = "peer_gone"  # a teammate presumed gone (peer, reason)
    PEER_BACK = "peer_back"  # a teammate heard again / restarted (peer)
    WORLD_DONE = "world_done"  # the world shows the leaf's effect already there: done without work
    END = "end"  # the robot leaves the run (reason: complete, stopped, timeout)


# The kinds that end a START of the same claim: one execution each.
EXECUTION_ENDS = frozenset({EventKind.DONE, EventKind.FAILED, EventKind.INTERRUPTED})

_TEXT_FIELDS = ("node", "label", "peer", "reason")


@dataclass(frozen=True)
class Event:
    """One thing a robot did or heard, stamped with the team clock."""

    time: float  # the team clock, simulated seconds
    robot: str  # the robot that records it
    kind: EventKind
    node: str = ""  # leaf id ("0.1.2"), "" when not about a leaf
    label: str = ""  # leaf label, "PickAndPlace(Cup)"
    peer: str = ""  # the other robot, "" when none
    claim: int = 0  # claim id, 0 when none
    reason: str = ""

    def to_dict(self) -> dict:
        """The JSON form: ``time``, ``robot`` and ``kind`` always, the other fields when set."""
        data: dict = {"time": self.time, "robot": self.robot, "kind": self.kind.value}
        for name in _TEXT_FIELDS:
            value = getattr(self, name)
            if value:
                data[name] = value
        if self.claim:
            data["claim"] = self.claim
        return data

    @classmethod
    def from_message(cls, msg: object, path: str = "TaskEvent", file: str | None = None) -> Event:
        """From a ``TaskEvent`` message: rospy's, or a bag reader's (any object with its fields).

        The time is the header's stamp (the team clock); bad contents raise :class:`InputError` as
        :meth:`from_dict` does.
        """
        try:
            stamp = msg.header.stamp  # type: ignore[attr-defined]
            data = {name: getattr(msg, name) for name in ("robot", "kind", "claim", *_TEXT_FIELDS)}
        except AttributeError as err:
            raise InputError(file, path, f"not a TaskEvent message ({err})") from None
        return cls.from_dict({"time": _seconds(stamp), **data}, path, file)

    @classmethod
    def from_dict(cls, data: object, path: str = "event", file: str | None = None) -> Event:
        """Parse the JSON form; bad data raises :class:`InputError` naming the field."""
        if not isinstance(data, Mapping):
            raise InputError(file, path, f"expected a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - {"time", "robot", "kind", "claim", *_TEXT_FIELDS})
        if unknown:
            raise InputError(file, f"{path}.{unknown[0]}", "unknown field")
        for key in ("time", "robot", "kind"):
            if key not in data:
                raise InputError(file, f"{path}.{key}", "missing")
        time = data["time"]
        if isinstance(time, bool) or not isinstance(time, int | float) or not math.isfinite(time):
            raise InputError(file, f"{path}.time", f"expected a finite number, got {time!r}")
        robot = data["robot"]
        if not isinstance(robot, str) or not robot:
            raise InputError(file, f"{path}.robot", f"expected a non-empty string, got {robot!r}")
        try:
            kind = EventKind(data["kind"])
        except ValueError:
            kinds = ", ".join(k.value for k in EventKind)
            raise InputError(file, f"{path}.kind", f"{data['kind']!r} is not one of {kinds}") from None
        text = {}
        for name in _TEXT_FIELDS:
            value = data.get(name, "")
            if not isinstance(value, str):
                raise InputError(file, f"{path}.{name}", f"expected a string, got {value!r}")
            text[name] = value
        claim = data.get("claim", 0)
        if isinstance(claim, bool) or not isinstance(claim, int) or claim < 0:
            raise InputError(file, f"{path}.claim", f"expected a non-negative integer, got {claim!r}")
        return cls(float(time), robot, kind, claim=claim, **text)


class Emit(Protocol):
    """How a part of the controller records an event: about ``leaf`` (its id and label), or a ``node``
    id alone, stamped by the controller with the team clock and its robot's name."""

    def __call__(self, kind: EventKind, leaf: Behaviour | None = None, *, node: str = "", peer: str = "",
                 claim: int = 0, reason: str = "") -> None: ...


def _seconds(stamp: object) -> float:
    """A ROS time in seconds: rospy's ``Time`` (``secs``, ``nsecs``) or a bag reader's (``sec``, ``nanosec``)."""
    if hasattr(stamp, "to_sec"):
        return float(stamp.to_sec())
    if hasattr(stamp, "nanosec"):
        return stamp.sec + stamp.nanosec * 1e-9
    return stamp.secs + stamp.nsecs * 1e-9
