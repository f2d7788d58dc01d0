"""The claim rule spoken: this robot's claims going out, and its answers to its teammates' claims.

:class:`~multi_robot_task_tree.robot.claims.ClaimBook` is the rule as bookkeeping (who holds what, what a
claim is answered); :class:`Negotiation` is who sends what, when (docs/claims.md, rules 1-4):

* a claim goes to every live teammate, is sent again every ``claim_resend_s`` to those that have not
  answered, and is given up (``release``) when denied, outbid, or not granted within
  ``claim_timeout_s``; a given-up leaf is cooled (its level set to 0) so the robot looks elsewhere;
* a teammate's claim is answered at once with ``grant`` or ``deny`` (one GRANT or DENY event per claim,
  however often it is resent), or held until this robot begins if it is formed and about to; a free
  robot whose own choice outranks the claimant denies it ("closer") and claims the step itself;
* teammates' grants, denies and releases are folded into the book, and what they decide (this robot's
  claim won or lost) is acted on: a won claim goes to the controller to start.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from ..peers import wire
from .claims import ClaimBook, ClaimEvents, ClaimIds, OwnClaim
from .clocks import TeamClock
from .events import Emit, EventKind
from .local_tree import LocalTree
from .reservations import Reservations
from .teammates import Link, Roster
from .tuning import ControllerParams
from .world_gate import WorldGate

log = logging.getLogger("multi_robot_task_tree.robot")


class Negotiation:
    """This robot's side of the claim rule's conversation.

    ``on_won(own)``: this robot's claim was won (the controller starts its leaf, or holds a won
    reservation until the robot is free and the tree allows it).
    """

    def __init__(self, robot: str, claims: ClaimBook, ids: ClaimIds, tree: LocalTree, *, choice: Reservations,
                 gate: WorldGate, roster: Roster, link: Link, params: ControllerParams, emit: Emit,
                 stats: dict[str, int], team_clock: TeamClock, wall_clock: Callable[[], float],
                 on_won: Callable[[OwnClaim], None]):
        self.robot, self.claims, self.ids, self.tree = robot, claims, ids, tree
        self.choice, self.gate, self.roster, self.link, self.params = choice, gate, roster, link, params
        self.emit, self.stats, self.on_won = emit, stats, on_won
        self.team_clock, self.wall_clock = team_clock, wall_clock
        self._sent_at = -1e9  # wall time this robot's pending claim last went out
        self._denied: set[tuple[str, int]] = set()  # (claimant, claim) already denied: one DENY event each
        self._before_begin: list[tuple[str, dict]] = []  # teammates' claims that came while formed

    # --- this robot's claims ----------------------------------------------------------------------
    def try_claim(self, now: float, after: tuple[str, ...] = (), position: tuple | None = None,
                  at: float | None = None) -> None:
        """Claim the allocation rule's pick; with ``after``, its pick once those leaves are done (a
        reservation, judged from ``position`` at team time ``at`` if given)."""
        choice = self.choice.choose(after, position, at)
        if choice is None or not self.gate.allows(choice.leaf):
            return
        leaf = choice.leaf
        claim = self.ids.next()
        own = self.claims.start_claim(leaf, claim, choice.potential, self.roster.live(), now, after=after,
                                      at=at if after else None)
        self.stats["claims"] += 1
        if after:
            self.stats["reservations"] += 1
        self._sent_at = now
        labels = ", ".join(self.tree.leaves[a].label for a in after)
        self.emit(EventKind.CLAIM, leaf, claim=claim, reason=f"reserved, after {labels}" if after else "")
        self.link.send(self._claim_msg(own))
        if own.won:
            self.on_won(own)

    def _claim_msg(self, own: OwnClaim) -> wire.Message:
        if own.after:
            at = own.at if own.at is not None else self.team_clock.now()
            return wire.reserve(own.node, own.claim, own.priority.potential, own.after, at)
        return wire.claim(own.node, own.claim, own.priority.potential)

    def follow_up(self, now: float) -> None:
        """A pending claim not granted within ``claim_timeout_s`` is given up; until then, the teammates
        that have not answered are asked again every ``claim_resend_s``."""
        own = self.claims.own
        if own is None or own.won:
            return
        if now - own.since > self.params.claim_timeout_s:
            self.stats["timeouts"] += 1
            self.give_up(self.claims.drop_own(), "timed out")
        elif now - self._sent_at >= self.params.claim_resend_s:
            # Answers are idempotent, so asking again is safe; it beats waiting out a lost message.
            self._sent_at = now
            for mate in own.waiting_for:
                self.link.send(self._claim_msg(own), to=mate)

    def deadlines(self) -> list[float]:
        """Wall times a pending claim is due to be sent again or given up."""
        own = self.claims.own
        if own is None or own.won:
            return []
        return [self._sent_at + self.params.claim_resend_s, own.since + self.params.claim_timeout_s]

    def give_up(self, own: OwnClaim | None, reason: str) -> None:
        """This robot's claim is over without a start: LOST, ``release``, and the leaf cooled."""
        if own is None:
            return
        self.stats["lost"] += 1
        leaf = self.tree.leaves[own.node]
        # Someone else works in this part of the tree: cool the leaf so the robot looks elsewhere.
        leaf.state.activation_level = 0.0
        self.emit(EventKind.LOST, leaf, claim=own.claim, reason=reason)
        self.link.send(wire.release(own.node, own.claim))
        log.debug("%s: claim on %s given up: %s", self.robot, leaf.label, reason)

    def apply(self, events: ClaimEvents) -> None:
        """Act on what the book decided: a claim lost is given up, a claim won started."""
        if events.lost is not None:
            self.give_up(events.lost, events.lost_reason)
        if events.won is not None:
            self.on_won(events.won)

    # --- teammates' claims --------------------------------------------------------------------------
    def on_claim(self, sender: str, msg: dict) -> None:
        """A teammate's claim or reservation (answered alike: the rule does not look at when a leaf may
        start; ``after`` and ``at`` only let a free robot judge, as the claimant did, whether it is closer)."""
        if not self.tree.begun and self.roster.formed:
            # Formed and about to begin (teammates begin within milliseconds of each other, not at one
            # instant): answer when this robot begins, on the activation it begins with. Answered now,
            # before it could judge the claim, it would grant it whatever its own priority, and which
            # of two free robots takes a step would depend on which began first.
            self._before_begin.append((sender, msg))
            return
        node, claim = msg["node"], msg["claim"]
        after = tuple(a for a in msg.get("after", ()) if a in self.tree.leaves)
        at = self.choice.judged_at(msg.get("at")) if after else None
        if self.choice.outranks(node, sender, msg["potential"], after, at):
            # We are free and this is our own best step, and we rank higher for it: the claimant
            # (typically a robot that just finished nearby work) should not take it from us.
            self._deny(sender, node, claim, f"{self.robot} is free and closer")
            self.stats["closer"] += 1
            self.try_claim(self.wall_clock(), after, None, at)
            return
        granted_before = (sender, claim) in self.claims.holds
        answer, events = self.claims.on_claim(sender, node, claim, msg["potential"])
        if answer.kind == "deny":
            self._deny(sender, node, claim, answer.reason)
        else:
            self.link.send(wire.grant(node, claim, sender), to=sender)
            if not granted_before:  # a resent claim gets the same answer again, but one event
                self.emit(EventKind.GRANT, self.tree.leaves.get(node), peer=sender, claim=claim)
        self.apply(events)

    def answer_waiting(self) -> None:
        """This robot begins: answer the claims that came while it was formed and about to."""
        waiting, self._before_begin = self._before_begin, []
        for sender, msg in waiting:
            self.on_claim(sender, msg)

    def _deny(self, claimant: str, node: str, claim: int, reason: str) -> None:
        self.link.send(wire.deny(node, claim, claimant, reason), to=claimant)
        if (claimant, claim) not in self._denied:
            self._denied.add((claimant, claim))
            self.emit(EventKind.DENY, self.tree.leaves.get(node), node=node, peer=claimant, claim=claim,
                      reason=reason)

    def on_grant(self, sender: str, msg: dict) -> None:
        if msg.get("to") == self.robot:
            self.apply(self.claims.on_grant(sender, msg["claim"]))

    def on_deny(self, sender: str, msg: dict) -> None:
        if msg.get("to") == self.robot:
            self.apply(self.claims.on_deny(sender, msg["claim"], msg.get("reason", "")))

    def on_release(self, sender: str, msg: dict) -> None:
        self.claims.on_release(sender, msg["claim"])
        self._before_begin = [(s, m) for s, m in self._before_begin
                              if not (s == sender and m["claim"] == msg["claim"])]
