"""Teammates' word that a step is done, believed only as the world shows it.

A teammate says a leaf is done in three ways: its ``done``, the ``done`` list of its digest (which also
repeats what it heard from others), and, in the paper's traffic mode, a ``states`` message in which it
owns a done leaf. A ``done`` is the one statement that ends work, so with a world
(:class:`~multi_robot_task_tree.robot.world_gate.WorldCheck`) it is believed only when the world shows
the step's effect: a ``done`` it contradicts (a lost process's last word, a peer with a stolen key)
leaves the step open. The world may lag the teammate by a pose message, so an unconfirmed ``done`` is
looked at again each cycle for ``done_grace_s``, then refused (counted, logged, PEER_DONE_REFUSED); a
later ``done`` or digest is checked anew (docs/claims.md, "The world").
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

from ..tree.nodes import Behaviour
from .claims import ClaimBook, ClaimEvents
from .events import Emit, EventKind
from .tuning import ControllerParams
from .world_gate import WorldCheck

log = logging.getLogger("multi_robot_task_tree.robot")


class DoneNews:
    """What teammates say is done, and which of it the world has yet to show.

    ``apply(events)``: act on what recording a 'done' decided (this robot's claim on a conflicting leaf
    is lost); the controller hands it to :meth:`Negotiation.apply`.
    """

    def __init__(self, robot: str, claims: ClaimBook, leaves: dict[str, Behaviour], world: WorldCheck | None, *,
                 params: ControllerParams, emit: Emit, stats: dict[str, int], wall_clock: Callable[[], float],
                 apply: Callable[[ClaimEvents], None]):
        self.robot, self.claims, self.leaves, self.world = robot, claims, leaves, world
        self.params, self.emit, self.stats, self.wall_clock, self.apply = params, emit, stats, wall_clock, apply
        self.unconfirmed: dict[str, tuple[str, float, bool]] = {}  # leaf -> (robot, wall since, refused)

    def on_done(self, sender: str, msg: dict) -> None:
        self.hear(sender, msg["node"])

    def on_states(self, sender: str, msg: dict) -> None:
        """The paper's traffic mode: every node's state. What it adds to the claims is what is done."""
        for status in msg["nodes"]:
            if status["done"] and status["owner"] == sender and status["node"] in self.leaves:
                self.hear(sender, status["node"])

    def hear_digest(self, done: Iterable[list[str]]) -> None:
        """A digest's ``done`` list: ``[leaf, robot that finished it]`` pairs."""
        for node, robot in done:
            self.hear(robot, node)

    def hear(self, robot: str, node: str) -> None:
        """A teammate says ``robot`` finished ``node`` (its 'done', a digest, a paper-mode 'states')."""
        leaf = self.leaves.get(node)
        if leaf is None or node in self.claims.done:
            self.apply(self.claims.on_done(robot, node))
            return
        if self.world is not None:
            answer = self.world.is_done(leaf)
            if not answer:
                pending = self.unconfirmed.get(node)
                if pending is None or pending[0] != robot:
                    self.unconfirmed[node] = (robot, self.wall_clock(), False)
                return
            self.unconfirmed.pop(node, None)
        self.apply(self.claims.on_done(robot, node))
        self.emit(EventKind.PEER_DONE, leaf, peer=robot)

    def recheck(self, now: float) -> None:
        """Teammates' 'done's the world did not show yet: believed once it does, refused after the grace."""
        assert self.world is not None  # nothing is unconfirmed without a world
        for node, (robot, since, refused) in list(self.unconfirmed.items()):
            leaf = self.leaves[node]
            if node in self.claims.done:
                del self.unconfirmed[node]
                continue
            answer = self.world.is_done(leaf)
            if answer:
                del self.unconfirmed[node]
                self.apply(self.claims.on_done(robot, node))
                self.emit(EventKind.PEER_DONE, leaf, peer=robot)
            elif not refused and now - since >= self.params.done_grace_s:
                self.unconfirmed[node] = (robot, since, True)
                self.stats["done_refused"] += 1
                reason = getattr(answer, "reason", "") or "the world does not show it done"
                log.warning("%s: %s says it finished %s, but %s; the step stays open", self.robot, robot,
                            leaf.label, reason)
                self.emit(EventKind.PEER_DONE_REFUSED, leaf, peer=robot, reason=reason)
