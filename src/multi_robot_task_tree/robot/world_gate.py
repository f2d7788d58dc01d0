"""The world asked before this robot claims or starts a step: what the messages cannot decide.

Messages can be lost or die with a robot; the world cannot (docs/claims.md, "The world"). Before a claim
and again when it is won, :class:`WorldGate` asks the world (:class:`WorldCheck`) whether the leaf's
precondition holds. If its effect is there already, the leaf is done without work (WORLD_DONE: a step
taken over from a robot presumed gone is exactly the one whose effect may be there); otherwise a leaf
the world holds back is not claimed again for ``world_retry_s``. A leaf whose OR has another branch
done or under way in the world does not start either: across a partition longer than the lease, the
world shows what the other side chose.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Protocol

from ..peers import wire
from ..tree.nodes import Behaviour
from .claims import ClaimBook, ClaimIds
from .events import Emit, EventKind
from .teammates import Link
from .tuning import ControllerParams

log = logging.getLogger("multi_robot_task_tree.robot")


class WorldCheck(Protocol):
    """What the world says about a leaf: its behaviour's precondition and effect, checked against the
    world the robot sees (the shared kinematic world, the sim's ground truth, or what vision sees).

    Each answer is true or false (``bool(answer)``) and says why in ``answer.reason``.
    """

    def may_start(self, leaf: Behaviour) -> object: ...

    def is_done(self, leaf: Behaviour) -> object: ...

    def under_way(self, leaf: Behaviour) -> object:
        """Someone is at work on the leaf's effect now (PickAndPlace: an arm is on the object)."""
        ...


class WorldGate:
    """Whether the world lets a leaf start now, and which leaves it holds back for a while.

    ``world`` None: the messages alone decide, as in the published implementation. ``refresh()``: the
    controller's tree refresh, after a leaf was found done in the world.
    """

    def __init__(self, robot: str, world: WorldCheck | None, claims: ClaimBook, ids: ClaimIds,
                 leaves: dict[str, Behaviour], *, link: Link, params: ControllerParams, emit: Emit,
                 stats: dict[str, int], wall_clock: Callable[[], float], refresh: Callable[[], None]):
        self.robot, self.world, self.claims, self.ids, self.leaves = robot, world, claims, ids, leaves
        self.link, self.params, self.emit, self.stats, self.wall_clock = link, params, emit, stats, wall_clock
        self.refresh = refresh
        self.blocked: dict[str, float] = {}  # leaf id -> wall time before which it is not claimed

    def held_back(self, leaf: Behaviour) -> bool:
        """The world said no to ``leaf`` less than ``world_retry_s`` ago."""
        return bool(self.blocked) and self.blocked.get(leaf.id, -math.inf) > self.wall_clock()

    def deadlines(self, now: float) -> list[float]:
        """Wall times a held-back leaf may be claimed again."""
        return [t for t in self.blocked.values() if t > now]

    def allows(self, leaf: Behaviour) -> bool:
        """The world lets ``leaf`` start now; if its effect is already there, the leaf is done (WORLD_DONE).

        Asked before a claim and again when it is won (the world may change during the round trip, and
        a step taken over from a robot presumed gone is exactly the one whose effect may be there: the
        robot died after finishing it, before its 'done' left). A leaf the world holds back is not
        claimed again for ``world_retry_s``.
        """
        if self.world is None:
            return True
        answer = self.world.may_start(leaf)
        if answer:
            return self._no_rival_branch(leaf)
        reason = getattr(answer, "reason", "") or "the world says it may not start"
        if self.world.is_done(leaf):
            self._done_in_the_world(leaf, reason)
            return False
        log.info("%s: %s may not start now: %s", self.robot, leaf.label, reason)
        self.hold_back(leaf)
        return False

    def _no_rival_branch(self, leaf: Behaviour) -> bool:
        """No leaf of another branch of an OR above ``leaf`` is done or under way in the world.

        The claim rule keeps two OR branches apart among robots that hear each other; across a partition
        longer than the lease each side may pick its own branch. The world shows the other side's choice:
        a rival leaf done there is done (WORLD_DONE, so the OR is decided), one under way holds ``leaf``
        back, and either way ``leaf`` does not start.
        """
        assert self.world is not None
        for other_id in sorted(self.claims.conflicts[leaf.id] - {leaf.id}):
            other = self.leaves[other_id]
            if other.state.done or other_id in self.claims.done:
                continue
            done = self.world.is_done(other)
            if done:
                self._done_in_the_world(other, getattr(done, "reason", "") or "its effect is there")
                self.hold_back(leaf)
                return False
            busy = self.world.under_way(other)
            if busy:
                log.info("%s: %s may not start now: %s, of another branch, is under way (%s)", self.robot,
                         leaf.label, other.label, getattr(busy, "reason", ""))
                self.hold_back(leaf)
                return False
        return True

    def _done_in_the_world(self, leaf: Behaviour, reason: str) -> None:
        """The world shows ``leaf``'s effect: it is done, by whoever did it; the team hears so."""
        self.stats["world_done"] += 1
        log.warning("%s: %s is already done in the world (%s); not doing it again", self.robot, leaf.label, reason)
        self.emit(EventKind.WORLD_DONE, leaf, reason=reason)
        leaf.state.done = True
        self.claims.finish(leaf.id, self.robot)
        self.link.send(wire.done(leaf.id, self.ids.next()))
        self.refresh()

    def hold_back(self, leaf: Behaviour) -> None:
        """Not claimed again for ``world_retry_s``: the world said no, so look elsewhere meanwhile."""
        self.stats["world_blocked"] += 1
        self.blocked[leaf.id] = self.wall_clock() + self.params.world_retry_s
        leaf.state.activation_level = 0.0
