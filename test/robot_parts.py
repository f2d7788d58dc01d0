"""Helpers for testing one part of a robot's controller on its own: a link that records what is sent, and a
list that records what is emitted. No sockets, no sleeps: the tests move fake clocks themselves."""

from __future__ import annotations

from dataclasses import dataclass, field

from multi_robot_task_tree.peers import wire


class SentLink:
    """A link that only records: ``sent`` holds ``(to, message)`` in order (to None: every teammate)."""

    def __init__(self) -> None:
        self.sent: list[tuple[str | None, dict]] = []

    def send(self, msg: dict, to: str | None = None) -> None:
        self.sent.append((to, msg))

    def poll(self, timeout_s: float = 0.0) -> list[dict]:
        return []

    def of(self, kind: str) -> list[tuple[str | None, dict]]:
        return [(to, msg) for to, msg in self.sent if msg["type"] == kind]


@dataclass
class Emitted:
    """An :class:`~multi_robot_task_tree.robot.events.Emit` that keeps ``(kind, node, peer, claim, reason)``."""

    events: list[tuple] = field(default_factory=list)

    def __call__(self, kind, leaf=None, *, node="", peer="", claim=0, reason="") -> None:
        self.events.append((kind, leaf.id if leaf is not None else node, peer, claim, reason))

    def kinds(self) -> list:
        return [e[0] for e in self.events]


def on_the_wire(msg: dict, robot: str = "pr2") -> dict:
    """``msg`` as the transport would send it (common fields added), checked against the schema."""
    return wire.validate({"v": wire.WIRE_VERSION, "robot": robot, "seq": 1, "time": 0.0, **msg})
