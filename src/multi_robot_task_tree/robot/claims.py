"""The claim rule: how a robot comes to own a leaf so that no two robots ever run the same step.

The paper's peer check ("publish, wait a loop, look whether a peer is active") leaves a window in which
two robots can both start the same node. Here a robot may start a leaf only after *every live teammate
has granted its claim*. The argument for why that makes duplicates impossible is in docs/claims.md; in
short:

* A robot that grants a conflicting claim while it has one of its own pending gives its own up, unless
  its own has the higher priority, in which case it denies instead. Priorities are totally ordered, so of
  two concurrent conflicting claims at most one collects the other's grant.
* A robot that has granted a claim records the hold and makes no conflicting claim of its own until the
  hold ends (the claimant released it, finished the leaf, or was presumed gone).

"Conflicting" covers the OR rule too: a leaf conflicts with itself and with every leaf in another branch
of any OR above it, so two robots can never start two alternatives of one OR.

A robot has at most two claims of its own: the one whose leaf it *runs*, and one more, pending or won:
a robot whose step is about to end may claim its next step (a *reservation*), so the claim's round trip
overlaps the end of its work instead of following it. A won reservation is held like a running leaf
(teammates are denied it) and started when the robot is free and the tree allows it.

This module is pure bookkeeping: it turns incoming claim messages into answers and tells the controller
when its own claim is won. It sends nothing itself and knows no clock but the ``now`` it is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..tree.nodes import Behaviour, TaskTree

CLAIMS_PER_INCARNATION = 1000


def claim_id(incarnation: int, counter: int) -> int:
    """The id of a robot's ``counter``-th claim in the life that began at ``incarnation`` (docs/claims.md).

    The incarnation is the process's start time in milliseconds, so ids are unique per robot across
    restarts as long as one life makes fewer claims than it lives milliseconds; answers are matched to
    claims by this id, and a digest's ``last_claim`` compares ids of one robot by it.
    """
    return incarnation * CLAIMS_PER_INCARNATION + counter


class ClaimIds:
    """This robot's claim ids, issued in order: one for each claim, and one for each 'done' it sends for
    a step the world showed done (which no claim of its own covered)."""

    def __init__(self, incarnation: int):
        self.incarnation = incarnation
        self.counter = 0

    def next(self) -> int:
        self.counter += 1
        return claim_id(self.incarnation, self.counter)

    @property
    def last(self) -> int:
        """The newest id issued (the incarnation's base before the first): what a digest says."""
        return claim_id(self.incarnation, self.counter)


@dataclass(frozen=True, order=True)
class Priority:
    """Who wins between two conflicting claims: higher potential, then the smaller robot name.

    The order is total and every robot computes it alike, so a tie never needs a timing trick.
    """

    potential: float
    rank: tuple[int, ...]  # the robot name, negated code points: smaller names rank higher

    @classmethod
    def of(cls, potential: float, robot: str) -> Priority:
        return cls(round(potential, 9), tuple(-ord(ch) for ch in robot) + (0,))


@dataclass
class Hold:
    """A claim on a leaf that this robot granted to another robot (or won itself)."""

    robot: str
    claim: int
    node: str


@dataclass
class OwnClaim:
    """This robot's claim in flight: the grants it still waits for.

    ``after``: leaves the claimant counted as done when it chose this one (its own step about to end,
    or a teammate's): a reservation, which may be won before the tree allows its leaf. ``at``: the team
    time the reservation was chosen for (when the step before it is expected to end).
    """

    node: str
    claim: int
    priority: Priority
    waiting_for: set[str]
    since: float
    won: bool = False
    after: tuple[str, ...] = ()
    at: float | None = None


@dataclass
class Answer:
    """What to send back for an incoming claim."""

    kind: str  # "grant" or "deny"
    reason: str = ""


@dataclass
class ClaimEvents:
    """What changed for the controller after a message: a claim won or lost."""

    won: OwnClaim | None = None
    lost: OwnClaim | None = None
    lost_reason: str = ""
    abandoned_for: list[str] = field(default_factory=list)


def conflict_sets(tree: TaskTree) -> dict[str, frozenset[str]]:
    """For each leaf id, the leaf ids that may not run on the team together with it.

    A leaf conflicts with itself and with each leaf under another child of any goal above it whose
    children exclude each other (``Goal.exclusive``: an OR).
    """
    conflicts: dict[str, set[str]] = {leaf.id: {leaf.id} for leaf in tree.leaves}
    for node in tree.nodes:
        if node.is_leaf or not node.exclusive:
            continue
        branches = [{leaf.id for leaf in child.leaves()} for child in node.children]
        for i, branch in enumerate(branches):
            others = set().union(*(b for j, b in enumerate(branches) if j != i))
            for leaf_id in branch:
                conflicts[leaf_id] |= others
    return {leaf_id: frozenset(ids) for leaf_id, ids in conflicts.items()}


class ClaimBook:
    """One robot's record of claims: its own, the holds it granted, and what is done."""

    def __init__(self, robot: str, tree: TaskTree):
        self.robot = robot
        self.conflicts = conflict_sets(tree)
        self.leaf_ids = {leaf.id for leaf in tree.leaves}
        self.holds: dict[tuple[str, int], Hold] = {}  # (robot, claim id) -> hold
        self.done: dict[str, str] = {}  # leaf id -> robot that finished it
        self.own: OwnClaim | None = None  # the claim pending, or won and not yet started
        self.running: OwnClaim | None = None  # the won claim whose leaf this robot runs

    def mine(self) -> list[OwnClaim]:
        """This robot's claims: the running one, then the pending or reserved one."""
        return [c for c in (self.running, self.own) if c is not None]

    # --- what the controller asks -----------------------------------------------------------------
    def holders(self) -> dict[str, str]:
        """Leaf id -> the robot holding it (granted or running), this robot's own won claims included and
        first; of two teammates' holds on one leaf, the one granted first."""
        held: dict[str, str] = {}
        for hold in self.holds.values():
            held.setdefault(hold.node, hold.robot)
        for own in self.mine():
            if own.won:
                held[own.node] = self.robot
        return held

    def granted(self) -> dict[str, str]:
        """Leaf id -> the teammate this robot granted it to (of two grants on one leaf, the later): what
        the allocation rule is told teammates hold."""
        return {hold.node: hold.robot for hold in self.holds.values()}

    def holder_of(self, leaf_id: str) -> str | None:
        """The robot holding ``leaf_id``, as :meth:`holders` has it."""
        return self.holders().get(leaf_id)

    def blocked(self, leaf_id: str) -> str | None:
        """Why this robot may not claim ``leaf_id`` now, or None if it may."""
        conflicts = self.conflicts[leaf_id]
        for other in conflicts:
            if other in self.done:
                return f"{other} done by {self.done[other]}"
        for hold in self.holds.values():
            if hold.node in conflicts:
                return f"{hold.node} held by {hold.robot}"
        if self.running is not None and self.running.node in conflicts:
            return f"{self.running.node} running here"  # the next step must not rival the one under way
        return None

    def start_claim(self, leaf: Behaviour, claim: int, potential: float, live_peers: set[str],
                    now: float, after: tuple[str, ...] = (), at: float | None = None) -> OwnClaim:
        """Open a claim; it is won at once when there is nobody to ask."""
        if self.own is not None:
            raise RuntimeError(f"{self.robot} already has claim {self.own.claim} on {self.own.node}")
        self.own = OwnClaim(leaf.id, claim, Priority.of(potential, self.robot), set(live_peers), now,
                            after=after, at=at)
        self.own.won = not self.own.waiting_for
        return self.own

    def drop_own(self) -> OwnClaim | None:
        """Forget this robot's pending or reserved claim (lost, abandoned, or refused by the world)."""
        own, self.own = self.own, None
        return own

    def begin_running(self) -> OwnClaim:
        """The won claim's leaf starts: it moves to the running slot, the other slot is free again."""
        own = self.own
        if own is None or not own.won:
            raise RuntimeError(f"{self.robot}: nothing won to run")
        if self.running is not None:
            raise RuntimeError(f"{self.robot}: {self.running.node} is still running")
        self.running, self.own = own, None
        return own

    def end_running(self) -> OwnClaim | None:
        """The running leaf ended (finished, failed or stopped)."""
        running, self.running = self.running, None
        return running

    def finish(self, leaf_id: str, robot: str) -> None:
        """Record ``leaf_id`` as done by ``robot`` and end every hold on it."""
        self.done.setdefault(leaf_id, robot)
        self.holds = {k: h for k, h in self.holds.items() if h.node != leaf_id}

    # --- incoming messages ----------------------------------------------------------------------
    def on_claim(self, robot: str, node: str, claim: int, potential: float) -> tuple[Answer, ClaimEvents]:
        """Answer a teammate's claim, giving up this robot's own claim if it loses."""
        events = ClaimEvents()
        if node not in self.leaf_ids:
            return Answer("deny", f"unknown leaf {node}"), events
        conflicts = self.conflicts[node]
        for other in conflicts:
            if other in self.done:
                return Answer("deny", f"{other} done by {self.done[other]}"), events
        if self.running is not None and self.running.node in conflicts:
            return Answer("deny", f"{self.running.node} running on {self.robot}"), events
        own = self.own
        if own is not None and own.node in conflicts:
            if own.won:
                return Answer("deny", f"{own.node} reserved by {self.robot}"), events
            if own.priority > Priority.of(potential, robot):
                return Answer("deny", f"outbid by {self.robot} on {own.node}"), events
            # The claimant ranks higher: give ours up, so at most one of the two collects both grants.
            events.lost, events.lost_reason = self.drop_own(), f"outbid by {robot}"
        self.holds[(robot, claim)] = Hold(robot, claim, node)
        return Answer("grant"), events

    def on_grant(self, robot: str, claim: int) -> ClaimEvents:
        own = self.own
        if own is None or own.claim != claim or own.won:
            return ClaimEvents()  # a late or duplicate grant: nothing to do
        own.waiting_for.discard(robot)
        if not own.waiting_for:
            own.won = True
            return ClaimEvents(won=own)
        return ClaimEvents()

    def on_deny(self, robot: str, claim: int, reason: str) -> ClaimEvents:
        own = self.own
        if own is None or own.claim != claim or own.won:
            return ClaimEvents()
        self.drop_own()
        return ClaimEvents(lost=own, lost_reason=f"denied by {robot}: {reason}")

    def on_release(self, robot: str, claim: int) -> None:
        self.holds.pop((robot, claim), None)

    def on_done(self, robot: str, node: str) -> ClaimEvents:
        events = ClaimEvents()
        if node not in self.leaf_ids:
            return events
        self.finish(node, robot)
        own = self.own
        if own is not None and own.node in self.conflicts[node]:
            # Pending, or reserved and not begun (a teammate presumed this robot gone took it over).
            events.lost, events.lost_reason = self.drop_own(), f"{node} done by {robot}"
        return events

    def on_digest(self, robot: str, held: set[int], last_claim: int) -> None:
        """End holds of ``robot`` that its digest shows are over.

        ``last_claim`` is the newest claim id the robot had issued when it sent the digest; a hold on
        a newer claim may have been granted after the digest left, so it stays.
        """
        for key, hold in list(self.holds.items()):
            if hold.robot == robot and hold.claim <= last_claim and hold.claim not in held:
                del self.holds[key]

    def peer_gone(self, robot: str) -> ClaimEvents:
        """A teammate is presumed gone: its holds end and this robot's claim stops waiting for it."""
        self.holds = {k: h for k, h in self.holds.items() if h.robot != robot}
        own = self.own
        if own is not None and not own.won and robot in own.waiting_for:
            own.waiting_for.discard(robot)
            if not own.waiting_for:
                own.won = True
                return ClaimEvents(won=own)
        return ClaimEvents()
