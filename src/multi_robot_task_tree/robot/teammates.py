"""Who is on the team and alive: teammates, heartbeats, the lease, incarnations, forming the team.

A robot keeps one :class:`Teammate` record per configured teammate in its :class:`Roster`. The roster
decides from what it hears (any message counts as a sign of life) and from the wall clock who is alive:
a teammate silent for ``lease_s`` is presumed gone (unless ``on_silence`` is ``wait``), one heard with a
new incarnation restarted, and in both cases what it held is void. It also says what this robot tells
the team about itself: ``hello`` when its process starts, a ``heartbeat`` every ``heartbeat_s``, and a
``digest`` (what it knows is done, what it holds) every ``digest_s`` and in answer to a ``hello``.

Forming is the exchange before a run: a robot is *formed* once it has every teammate's digest (so it
knows what is done before it takes anything), and the team is formed once every teammate's heartbeat
says the same of it, so robots whose processes came up at different times begin together
(docs/claims.md, "Failures").

Teammates on another task tree are ignored (their messages are dropped here) and reported once.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from ..peers import wire
from .claims import ClaimBook, ClaimIds
from .events import Emit, EventKind
from .tuning import ControllerParams

log = logging.getLogger("multi_robot_task_tree.robot")

# Wall s between a formed robot's heartbeats while its team forms, and an unformed one's digests.
FORMING_HEARTBEAT_S = 0.05
GREETINGS = frozenset({"hello", "heartbeat", "digest"})  # the messages that name the sender's tree


class Link(Protocol):
    """What the controller and its parts talk through (a PeerTransport in practice)."""

    def send(self, msg: dict, to: str | None = None) -> None: ...

    def poll(self, timeout_s: float = 0.0) -> list[dict]: ...


@dataclass
class Teammate:
    name: str
    last_heard: float
    alive: bool = True
    incarnation: int = -1
    busy: bool = False
    complete: bool = False  # it knows the whole task is done
    synced: bool = False  # we have its digest: we know what it knows is done
    formed: bool = False  # it says it has every teammate's digest, or is in the run: it may begin
    other_tree: bool = False  # it runs a different task tree: everything it says is ignored


class RobotStatus(Protocol):
    """What this robot says of itself in its heartbeats (the controller answers)."""

    @property
    def busy(self) -> bool: ...

    @property
    def complete(self) -> bool: ...

    @property
    def begun(self) -> bool: ...


class Roster:
    """This robot's teammates, their liveness, and what it tells them about itself.

    ``on_gone(name)`` is called when a teammate's claims are void (presumed gone, or restarted): the
    controller ends its holds in the claim book.
    """

    def __init__(self, robot: str, names: list[str], *, link: Link, params: ControllerParams, tree_digest: str,
                 ids: ClaimIds, claims: ClaimBook, status: RobotStatus, emit: Emit, stats: dict[str, int],
                 wall_clock: Callable[[], float], on_gone: Callable[[str], None]):
        self.robot, self.link, self.params, self.tree_digest = robot, link, params, tree_digest
        self.ids, self.claims, self.status, self.emit, self.stats = ids, claims, status, emit, stats
        self.wall_clock, self.on_gone = wall_clock, on_gone
        now = wall_clock()
        self.members = {name: Teammate(name, now) for name in names if name != robot}
        self.last_heartbeat = -1e9
        self.last_digest = now

    # --- what the team knows ----------------------------------------------------------------------
    @property
    def synced(self) -> bool:
        """Every live teammate's digest is in: a robot takes nothing before (a restarted robot learns what
        is done). A teammate that never answers is presumed gone after the lease, so this cannot block
        for ever."""
        return all(mate.synced for mate in self.members.values() if mate.alive)

    @property
    def formed(self) -> bool:
        """This robot has every teammate's digest, or is in the run already (what its heartbeat says)."""
        return self.status.begun or all(mate.synced for mate in self.members.values())

    @property
    def team_formed(self) -> bool:
        """This robot and every teammate say they are formed: the team may begin."""
        return self.formed and all(mate.formed for mate in self.members.values())

    @property
    def all_complete(self) -> bool:
        """Every live teammate knows the task is done."""
        return all(mate.complete for mate in self.members.values() if mate.alive)

    def live(self) -> set[str]:
        return {name for name, mate in self.members.items() if mate.alive}

    # --- what this robot says ---------------------------------------------------------------------
    def hello(self) -> wire.Message:
        return wire.hello(self.tree_digest, self.ids.incarnation)

    def heartbeat(self) -> wire.Message:
        status = self.status
        return wire.heartbeat(self.tree_digest, self.ids.incarnation, busy=status.busy,
                              complete=status.complete, formed=self.formed)

    def digest(self) -> wire.Message:
        held = [(own.node, own.claim) for own in self.claims.mine()]
        return wire.digest(self.tree_digest, self.claims.done, held, self.ids.last)

    def send_heartbeat_if_due(self, now: float, interval_s: float | None = None) -> bool:
        """A heartbeat if ``interval_s`` (default ``heartbeat_s``) has passed since the last; True if sent."""
        if now - self.last_heartbeat < (self.params.heartbeat_s if interval_s is None else interval_s):
            return False
        self.last_heartbeat = now
        self.link.send(self.heartbeat())
        return True

    def send_digest_if_due(self, interval_s: float | None = None) -> None:
        now = self.wall_clock()
        if now - self.last_digest >= (self.params.digest_s if interval_s is None else interval_s):
            self.last_digest = now
            self.link.send(self.digest())

    def announce(self, now: float) -> None:
        """The cycle's heartbeat and digest, when due; a complete robot's digest to every teammate still
        at work with its heartbeat (one may have missed a 'done': give it the full picture)."""
        if self.send_heartbeat_if_due(now) and self.status.complete:
            for mate in self.members.values():
                if mate.alive and not mate.complete:
                    self.link.send(self.digest(), to=mate.name)
        self.send_digest_if_due()

    def deadlines(self) -> list[float]:
        """Wall times something is due: the next heartbeat and digest, and each live teammate's lease."""
        p = self.params
        due = [self.last_heartbeat + p.heartbeat_s, self.last_digest + p.digest_s]
        if p.on_silence == "takeover":
            due += [mate.last_heard + p.lease_s for mate in self.members.values() if mate.alive]
        return due

    # --- what this robot hears --------------------------------------------------------------------
    def admit(self, sender: str | None, msg: dict) -> bool:
        """Whether ``msg`` is a teammate's on this robot's tree; if it is, it counts as a sign of life."""
        mate = self.members.get(sender) if sender is not None else None
        if mate is None:
            return False  # not on our team: dropped (the transport already checked who sent it)
        if msg["type"] in GREETINGS:
            other_tree = msg.get("tree") != self.tree_digest
            if other_tree and not mate.other_tree:
                self.stats["rejected_tree"] += 1
                log.warning("%s: %s runs a different task tree; ignoring it", self.robot, sender)
                if mate.alive:
                    mate.alive = False
                    self.emit(EventKind.PEER_GONE, peer=sender, reason="runs a different task tree")
            mate.other_tree = other_tree
        if mate.other_tree:
            return False
        self._heard(mate, msg)
        return True

    def _heard(self, mate: Teammate, msg: dict) -> None:
        mate.last_heard = self.wall_clock()
        incarnation = msg.get("incarnation")
        if incarnation is not None and incarnation != mate.incarnation:
            if mate.incarnation != -1:
                # The teammate restarted: whatever its old process held is void.
                log.info("%s: %s restarted (incarnation %s)", self.robot, mate.name, incarnation)
                self.emit(EventKind.PEER_BACK, peer=mate.name, reason=f"restarted (incarnation {incarnation})")
                self.on_gone(mate.name)
            mate.incarnation = incarnation
        if not mate.alive:
            log.info("%s: %s is back", self.robot, mate.name)
            mate.alive = True
            self.emit(EventKind.PEER_BACK, peer=mate.name, reason="heard again")

    def on_hello(self, sender: str, msg: dict) -> None:
        # Answer with our digest so a (re)joining robot learns what is done before it takes anything.
        # (Not with a heartbeat too: a robot that lacks our digest answers a heartbeat with a hello, so
        # with the digest lost the two would ping-pong; the periodic heartbeat says we are formed.)
        self.link.send(self.digest(), to=sender)

    def on_heartbeat(self, sender: str, msg: dict) -> None:
        mate = self.members[sender]
        mate.busy = bool(msg.get("busy"))
        mate.complete = bool(msg.get("complete"))
        mate.formed = bool(msg.get("formed"))
        if not mate.synced:
            # Our hello may have gone out before its socket was up: ask again, it answers with a digest.
            self.link.send(self.hello(), to=sender)

    def mark_synced(self, sender: str) -> None:
        """The teammate's digest is in: this robot knows what it knows is done."""
        self.members[sender].synced = True

    def check_liveness(self, now: float) -> None:
        """Presume gone, and void the claims of, every teammate silent for the lease (``on_silence``
        ``takeover``; with ``wait`` a silent teammate keeps its claims and is still asked)."""
        if self.params.on_silence == "wait":
            return  # nothing is ever done twice
        for mate in self.members.values():
            if mate.alive and now - mate.last_heard > self.params.lease_s:
                mate.alive = False
                if mate.complete:  # it knew the task was done: it left, as it should
                    log.info("%s: %s has left (task complete)", self.robot, mate.name)
                else:
                    log.warning("%s: %s silent for %.2f s, presumed gone; its claims are released",
                                self.robot, mate.name, now - mate.last_heard)
                reason = "left, task complete" if mate.complete else f"silent for {now - mate.last_heard:.2f} s"
                self.emit(EventKind.PEER_GONE, peer=mate.name, reason=reason)
                self.on_gone(mate.name)

    # --- before and at the start ------------------------------------------------------------------
    def begin(self, now: float) -> None:
        """The run starts: every teammate gets a full lease from now, heard from yet or not."""
        for mate in self.members.values():
            mate.last_heard = max(mate.last_heard, now)

    def form_team(self, timeout_s: float, listen: Callable[[float], None]) -> bool:
        """Exchange hellos and digests until every teammate is heard and synced, and every teammate says
        the same of itself; ``listen(timeout_s)`` answers teammates meanwhile (the controller's
        ``keep_alive``).

        The second half is what makes a team begin together: processes that came up at different
        times on a loaded machine are synced at different times, and a robot that began as soon as it
        had its own digests would claim while a teammate was still starting up (its grants late, the
        first step late). A teammate in the run already says it is formed, so a restarted robot rejoins
        at once. Returns False if some teammate did not get there within ``timeout_s`` (the run may
        still start: a teammate that never answers is presumed gone after the lease).
        """
        deadline = self.wall_clock() + timeout_s
        said_formed = False
        while True:
            now = self.wall_clock()
            if self.formed:
                # Say so at once, and often while teammates wait for it: a message to a teammate whose
                # socket is not connected yet is lost, and the regular heartbeat is a quarter second away.
                # At once even when this robot is the last to form and leaves now: the rest wait for it.
                self.send_heartbeat_if_due(now, FORMING_HEARTBEAT_S if said_formed else 0.0)
                said_formed = True
            if self.team_formed:
                return True
            if now > deadline:
                return False
            listen(0.02)
            # Digests repair any lost hello, so an unformed robot sends them often, but not on every
            # wake-up: two unformed robots would wake each other with digests every millisecond or two.
            self.send_digest_if_due(FORMING_HEARTBEAT_S if not self.formed else self.params.digest_s)
