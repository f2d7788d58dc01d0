"""One robot's controller: the update loop, the work mutex, the peer check and Activate.

Per cycle, the controller

1. folds in what teammates said (claims, grants, done steps, heartbeats, digests);
2. sets each leaf's team-wide flags from its :class:`~multi_robot_task_tree.robot.claims.ClaimBook`,
   then lets :mod:`~multi_robot_task_tree.tree.activation` refresh goals, potentials and levels;
3. when the robot is free (the work mutex is not held) and has no claim in flight, it claims the best
   candidate leaf: the peer check of the paper becomes a claim that every live teammate must grant
   (docs/claims.md), so two robots that pass the check in the same loop cannot both start the leaf;
   a robot whose step ends within ``reserve_lead_s`` claims the step it will take next (a
   reservation), so the round trip is over by the time it is free;
4. when the claim is won it takes the mutex, marks the leaf active and starts the behaviour (a won
   reservation waits until the robot is free and the tree allows the leaf); when the behaviour ends it
   marks the leaf done (or releases it on failure) and frees the mutex.

The controller knows nothing of ROS or sockets: it talks through a ``link`` with ``send(msg, to=None)``
and ``poll(timeout_s) -> list[dict]`` (a :class:`~multi_robot_task_tree.peers.transport.PeerTransport`
in practice), runs work through a
:class:`~multi_robot_task_tree.behaviours.base.BehaviourExecutor`, and tells what it did and heard as
:class:`~multi_robot_task_tree.robot.events.Event` records through ``on_event``.

Two clocks, both injected (:mod:`.clocks`): the *team clock* (simulated seconds: ``/clock`` in pybullet
mode, the kinematic clock in kinematic mode) paces the loop and stamps every event; *wall time*
(monotonic) times what protects against real processes and networks: heartbeats, the lease, claim
timeouts and resends, the digest period. A lease on simulated time at 25x real time would be 80 ms of
wall time, shorter than a process pause on a loaded machine.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from dataclasses import fields as dataclass_fields
from typing import Protocol

from ..behaviours.base import BehaviourExecutor, Point
from ..tree import activation
from ..tree.activation import ActivationParams
from ..tree.nodes import Behaviour, TaskTree
from . import allocation
from .allocation import Allocator, Choice
from .claims import ClaimBook, ClaimEvents, OwnClaim, Priority
from .clocks import TeamClock
from .events import Event, EventKind

log = logging.getLogger("multi_robot_task_tree.robot")

TRAFFIC_MODES = ("changes", "paper")
SILENCE_POLICIES = ("takeover", "wait")
FORMING_HEARTBEAT_S = 0.05  # wall s between a formed robot's heartbeats while its team forms, and an unformed one's digests
STATES_PER_MESSAGE = 200  # a node's status is ~110 bytes of JSON: 200 stay well under the 64 KiB limit
_UNFLAGGED = (False, False, "")  # a leaf's team flags when no one has finished or holds it: peer_done, peer_active, owner
# Periods of spreading done one by one; beyond this many, in closed form (the same levels, in one pass).
SPREAD_ONE_BY_ONE = 3
# Messages after which a free robot decides at once, not at the next tick: they can open a step (a
# denied claim, a released or finished leaf, a digest's dones). Not 'states' or 'claim': a cycle sends
# them, so waking on them would set two robots cycling each other as fast as they can.
DECISIVE = frozenset({"deny", "release", "done", "digest"})


class Link(Protocol):
    def send(self, msg: dict, to: str | None = None) -> None: ...

    def poll(self, timeout_s: float = 0.0) -> list[dict]: ...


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


@dataclass
class ControllerParams:
    """Tuning of one robot's loop and protocol.

    ``loop_hz`` is in cycles per simulated second (the team clock); every ``*_s`` is wall seconds.
    """

    activation: ActivationParams = field(default_factory=ActivationParams)
    loop_hz: float = 20.0  # the published implementation's loop rate
    heartbeat_s: float = 0.25  # how often a robot says it is alive
    # A teammate silent this long is presumed gone and its claims are released. Well above the longest
    # pause a healthy process has on a loaded 2-core machine (safety rests on it: docs/claims.md).
    lease_s: float = 2.0
    claim_timeout_s: float = 0.5  # a claim not granted by then is given up and retried
    claim_resend_s: float = 0.1  # unanswered teammates get the claim again this often (lost messages)
    digest_s: float = 1.0  # how often a robot sends the summary that repairs lost messages
    max_attempts: int = 3  # failed tries of one leaf after which this robot leaves it to others
    # A step the world says may not start now (its object is held, say) is not claimed again before this.
    world_retry_s: float = 0.5
    # A teammate's 'done' the world does not show yet is checked again for this long before it is refused
    # (the world's view may lag the teammate's by a pose message).
    done_grace_s: float = 1.0
    traffic: str = "changes"  # "changes": send on change; "paper": every node to every peer every cycle
    # What a silent teammate's claims become after the lease (docs/claims.md, "Assumptions"):
    # "takeover": released, the team carries on (a cut-off robot that still works may be duplicated);
    # "wait": kept, and its grant still awaited (never a duplicate; a dead robot stalls its part).
    on_silence: str = "takeover"
    # Which free step a robot claims (robot/allocation.py): "paper", the published nearest-first rule;
    # "lookahead", every robot plans the team's remaining work and claims its own part. The look-ahead
    # needs a model of the team (where each robot starts, how long steps take), so the Controller is
    # given the allocator built from it; without one only "paper" can be chosen here.
    allocation: str = "paper"
    # A robot whose running step ends within this many wall seconds (when the executor can say when:
    # ``ends_at``) claims the step it will take next, as it would choose once free; 0: never. So the
    # claim's round trip to every teammate overlaps the end of the work instead of following it.
    reserve_lead_s: float = 0.15

    def __post_init__(self) -> None:
        if self.loop_hz <= 0:
            raise ValueError(f"loop_hz must be > 0, got {self.loop_hz}")
        if self.lease_s <= self.heartbeat_s:
            raise ValueError(f"lease_s ({self.lease_s}) must exceed heartbeat_s ({self.heartbeat_s})")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")
        if self.traffic not in TRAFFIC_MODES:
            raise ValueError(f"traffic must be one of {TRAFFIC_MODES}, got {self.traffic!r}")
        if self.on_silence not in SILENCE_POLICIES:
            raise ValueError(f"on_silence must be one of {SILENCE_POLICIES}, got {self.on_silence!r}")
        if self.allocation not in allocation.MODES:
            raise ValueError(f"allocation must be one of {allocation.MODES}, got {self.allocation!r}")
        if not self.reserve_lead_s >= 0.0:
            raise ValueError(f"reserve_lead_s must be >= 0, got {self.reserve_lead_s}")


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


class Controller:
    """The per-robot decision loop over a shared task tree."""

    def __init__(
        self,
        robot: str,
        tree: TaskTree,
        teammates: list[str],
        link: Link,
        executor: BehaviourExecutor,
        potential: Callable[[Behaviour, Point], float],
        place_of: Callable[[Behaviour], Point],
        params: ControllerParams | None = None,
        *,
        can_do: Callable[[Behaviour], bool] = lambda leaf: True,
        work: Callable[[Behaviour], float] | None = None,
        world: WorldCheck | None = None,
        on_event: Callable[[Event], None] | None = None,
        team_clock: TeamClock,
        wall_clock: Callable[[], float] = time.monotonic,
        incarnation: int | None = None,
        allocator: Allocator | None = None,
    ):
        self.robot = robot
        self.tree = tree
        self.tree_digest = tree.digest()
        self.link = link
        self.executor = executor
        self.potential = potential
        self.place_of = place_of
        self.params = params or ControllerParams()
        self.can_do = can_do
        # A robot-independent estimate of a leaf's work (e.g. metres from object to place), in the
        # units of 1 / potential; with it, OR alternatives are weighed by their whole branch.
        self.work = work
        # The world, asked before a step starts and before a teammate's 'done' is believed (None: the
        # messages alone decide, as in the published implementation).
        self.world = world
        self.on_event = on_event  # every Event, as it happens (the journal, the ROS topic)
        self._detours: dict[str, float] = {}
        self.team_clock = team_clock
        self.wall_clock = wall_clock
        self.incarnation = incarnation if incarnation is not None else int(time.time() * 1000)
        now = wall_clock()
        self.team = {name: Teammate(name, now) for name in teammates if name != robot}
        self.claims = ClaimBook(robot, tree)
        self.root_inflow = activation.root_inflow(tree, self.params.activation)
        self.leaves = {leaf.id: leaf for leaf in tree.leaves}
        self.running: Behaviour | None = None  # holding the work mutex (its claim: claims.running)
        self._reserved_for: int | None = None  # the running claim a reservation was looked for (once each)
        self._position: tuple | None = None  # the gripper position a choice is made from (None: the executor's)
        self._choice_time: float | None = None  # the team time a choice is made for (None: now)
        self.failures: dict[str, int] = {}
        self._spread_at: float | None = None  # team time up to which activation has been spread (None: not begun)
        self._detours_key: tuple | None = None  # the team flags the OR detours were computed for
        self._allowed: set[str] = set()  # leaves every goal above allows now (potentials only for these)
        self._allowed_at_spread: set[str] = set()  # the allowed leaves when activation last spread
        self._refreshed_for: tuple | None = None  # the claim book's _book_key at the last _refresh_tree
        self._team_flags: dict[str, tuple] | None = None  # leaf -> its team flags at the last refresh, if any set
        self._flags_running: Behaviour | None = None  # the running leaf at the last refresh
        self._claims_before_begin: list[tuple[str, dict]] = []  # teammates' claims that came while formed
        self._denied: set[tuple[str, int]] = set()  # (claimant, claim) already denied: one DENY event each
        self._world_blocked: dict[str, float] = {}  # leaf id -> wall time before which it is not claimed
        self._unconfirmed: dict[str, tuple[str, float, bool]] = {}  # leaf -> (robot, wall since, refused)
        self.cycle = 0
        self._claim_counter = 0
        self._claim_sent_at = -1e9
        self._last_heartbeat = -1e9
        self._last_digest = now
        self._announced: dict[str, tuple] = {}
        self.stats = {"claims": 0, "won": 0, "lost": 0, "timeouts": 0, "rejected_tree": 0, "closer": 0,
                      "ticks": 0, "late_ticks": 0, "world_blocked": 0, "world_done": 0,
                      "done_refused": 0, "reservations": 0}
        # The seam to the allocation rule: told the team's state every cycle, asked when free.
        self.allocator = allocator if allocator is not None else allocation.NearestFirst()
        if self.allocator.mode != self.params.allocation:
            raise ValueError(f"allocation {self.params.allocation!r} asked for, but the allocator given is "
                             f"{self.allocator.mode!r} (a look-ahead is built from the team's model: "
                             f"allocation.LookAhead)")
        self.link.send(self._hello())

    # --- the loop -------------------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """The whole task is done on the team, as far as this robot knows."""
        return self.tree.root.state.peer_done

    @property
    def busy(self) -> bool:
        return self.running is not None

    @property
    def finished(self) -> bool:
        """Done here, and every live teammate knows the task is done too: the robot may leave.

        Leaving earlier could strand a teammate that missed a 'done' (it would presume the leavers
        gone and redo their steps), so a complete robot stays and repeats its digest until then.
        """
        return self.complete and not self.busy and all(
            mate.complete for mate in self.team.values() if mate.alive)

    def step(self) -> None:
        """One update cycle: what has arrived, then :meth:`cycle`."""
        self.handle(self.link.poll(0.0))
        self.cycle_once()

    def cycle_once(self) -> None:
        """One update cycle on what has been handled so far (``run`` handles messages as they arrive)."""
        now = self.wall_clock()
        self.cycle += 1
        self._check_liveness(now)
        if self._unconfirmed:
            self._recheck_dones(now)
        self._poll_behaviour()
        self._refresh_tree(cycles=self._due_cycles())
        self.allocator.observe(self.team_clock.now(), self.claims.done, self._held())
        own = self.claims.own
        if own is not None and not own.won:
            if now - own.since > self.params.claim_timeout_s:
                self.stats["timeouts"] += 1
                self._give_up_claim(self.claims.drop_own(), "timed out")
            elif now - self._claim_sent_at >= self.params.claim_resend_s:
                # Answers are idempotent, so asking again is safe; it beats waiting out a lost message.
                self._claim_sent_at = now
                for mate in own.waiting_for:
                    self.link.send(self._claim_msg(own), to=mate)
        self._start_reserved(now)
        if self.claims.own is None and not self.complete and self._synced():
            if not self.busy:
                self._try_claim(now)
            elif self._reservation_due():
                self._try_reserve(now)
        self._announce(now)

    def keep_alive(self, timeout_s: float = 0.0) -> None:
        """Before the run starts: answer teammates and send heartbeats, but take nothing."""
        self.handle(self.link.poll(timeout_s))
        self._send_heartbeat_if_due(self.wall_clock())

    @property
    def begun(self) -> bool:
        """In the run: :meth:`begin` was called (it starts the spreading of activation)."""
        return self._spread_at is not None

    @property
    def formed(self) -> bool:
        """This robot has every teammate's digest, or is in the run already (what its heartbeat says)."""
        return self.begun or all(mate.synced for mate in self.team.values())

    @property
    def team_formed(self) -> bool:
        """This robot and every teammate say they are formed: the team may begin."""
        return self.formed and all(mate.formed for mate in self.team.values())

    def form_team(self, timeout_s: float) -> bool:
        """Before the run: exchange hellos and digests until every teammate is heard and synced, and
        every teammate says the same of itself.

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
                self._send_heartbeat_if_due(now, FORMING_HEARTBEAT_S if said_formed else 0.0)
                said_formed = True
            if self.team_formed:
                return True
            if now > deadline:
                return False
            self.keep_alive(0.02)
            # Digests repair any lost hello, so an unformed robot sends them often, but not on every
            # wake-up: two unformed robots would wake each other with digests every millisecond or two.
            self._send_digest_if_due(FORMING_HEARTBEAT_S if not self.formed else self.params.digest_s)

    def remember_done(self, labels: set[str]) -> None:
        """Leaves this robot finished in an earlier life (its journal): done, and told in its digests."""
        for leaf in self.tree.leaves:
            if leaf.label in labels:
                leaf.state.done = True
                self.claims.finish(leaf.id, self.robot)

    def end(self, reason: str) -> None:
        """Leave the run: INTERRUPTED if a behaviour is under way, END, and a last heartbeat.

        ``reason`` says why ("complete", "stopped", "timeout"). The caller stops the behaviour itself
        (an executor may or may not be able to cancel it); the heartbeat tells teammates whether the
        task is complete, so they do not wait a lease for a robot that left as it should.
        """
        if self.running is not None:
            own = self.claims.running
            self._emit(EventKind.INTERRUPTED, self.running, claim=own.claim if own else 0, reason=reason)
        self._emit(EventKind.END, reason=reason)
        self.link.send(self._heartbeat())

    def begin(self) -> None:
        """Start the run: every teammate gets a full lease from now, heard from yet or not."""
        now = self.wall_clock()
        for mate in self.team.values():
            mate.last_heard = max(mate.last_heard, now)
        self._spread_at = self.team_clock.now() - 1.0 / self.params.loop_hz  # the first step spreads once
        self._emit(EventKind.BEGIN)
        waiting, self._claims_before_begin = self._claims_before_begin, []
        for sender, msg in waiting:
            self._on_claim(sender, msg)

    def run(self, should_stop: Callable[[], bool], after_step: Callable[[], None] | None = None, *,
            every_period: bool = False) -> None:
        """The update loop, from :meth:`begin` until ``should_stop()``.

        It cycles at ``params.loop_hz`` of team time while there is something to decide (a leaf's level
        rising towards the threshold, a behaviour whose end only polling shows) and otherwise sleeps
        until the next message or the next deadline: a heartbeat, the digest, a lease running out, a
        claim to resend or give up, the behaviour's end when the executor knows it (``ends_at()``).
        Messages are answered as they arrive; one that may open a step (a done, a release, a deny...)
        makes a free robot decide at once. Activation keeps to team time whatever the pace (see
        :meth:`_due_cycles`). ``every_period``: cycle every period regardless (the ROS node, which
        publishes the tree's state each cycle). ``after_step`` runs after every cycle.
        """
        self.begin()
        clock = self.team_clock
        period = 1.0 / self.params.loop_hz
        start = clock.now()
        self.handle(self.link.poll(0.0))
        while not should_stop():
            self.cycle_once()
            if after_step is not None:
                after_step()
            # Ticks keep to one grid from the start: a cycle a message called for does not shift it,
            # and a loop that fell behind resumes at the next tick rather than in a burst.
            next_tick = start + (math.floor((clock.now() - start) / period + 1e-9) + 1) * period
            tick = next_tick if every_period or self._deciding() else None
            self._wait(tick, should_stop)
            if tick is not None and (late := clock.now() - tick) >= 0:  # woken by the tick itself
                self.stats["ticks"] += 1
                self.stats["late_ticks"] += late > period  # the loop did not keep its period

    def _wait(self, tick: float | None, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Answer teammates until ``tick`` (team time), a deadline, or a message that calls for a decision.

        ``should_stop`` is asked while waiting too: a team clock that stops (the sim shut down first)
        must not keep the robot waiting for a tick that never comes.
        """
        clock = self.team_clock
        while not should_stop():
            ends = getattr(self.executor, "ends_at", None) if self.running is not None else None
            ends_at = ends() if ends is not None else None
            due = [t for t in (tick, ends_at) if t is not None]
            team_left = min(due) - clock.now() if due else math.inf
            wall_left = self._next_deadline() - self.wall_clock()
            if ends_at is not None and self._may_reserve():
                wall_left = min(wall_left, clock.wall_for(ends_at - clock.now()) - self.params.reserve_lead_s)
            if team_left <= 0 or wall_left <= 0:
                return
            messages = self.link.poll(min(wall_left, clock.wall_for(team_left)))
            if not messages:
                continue
            due = self._due_cycles()
            if due:
                self._refresh_tree(cycles=due)  # the periods that passed, on what was known then
            self.handle(messages)
            # The allocation rule times teammates' steps from when their holds were first seen.
            self.allocator.observe(clock.now(), self.claims.done, self._held())
            self._start_reserved(self.wall_clock())  # a 'done' may have allowed what this robot reserved
            if (not self.busy and self.claims.own is None and not self.complete
                    and any(m["type"] in DECISIVE for m in messages)):
                return

    def _deciding(self) -> bool:
        """Whether the next period's cycle may decide something that no message or deadline will announce."""
        if self.params.traffic == "paper":
            return True  # its 'states' every cycle are the published scheme's defining cost
        if self.running is not None:
            return getattr(self.executor, "ends_at", None) is None  # only polling shows when it ends
        if self.claims.own is not None or self.complete or not self._synced():
            return False  # answers, dones and digests arrive as messages (a reservation: the 'done')
        # Free, and nothing over the threshold (else it would have claimed): a leaf it may take is
        # still on its way up, or nothing can change until a teammate says something.
        return any(self.leaves[leaf].state.activation_potential > 0.0 for leaf in self._allowed)

    def _next_deadline(self) -> float:
        """The wall time of the next thing due: heartbeat, digest, a lease, a claim's resend or timeout."""
        p = self.params
        due = [self._last_heartbeat + p.heartbeat_s, self._last_digest + p.digest_s]
        if p.on_silence == "takeover":
            due += [mate.last_heard + p.lease_s for mate in self.team.values() if mate.alive]
        own = self.claims.own
        if own is not None and not own.won:
            due += [self._claim_sent_at + p.claim_resend_s, own.since + p.claim_timeout_s]
        elif own is not None and not self.busy:
            due.append(self._reservation_expires(own))
        now = self.wall_clock()
        due += [t for t in self._world_blocked.values() if t > now]
        if self._unconfirmed:
            due.append(now + 1.0 / p.loop_hz)  # a 'done' the world may show any moment: look each period
        return min(due)

    # --- incoming -------------------------------------------------------------------------------
    def handle(self, messages: list[dict]) -> None:
        for msg in messages:
            sender = msg.get("robot")
            mate = self.team.get(sender)
            if mate is None:
                continue  # not on our team: dropped (the transport already checked who sent it)
            kind = msg["type"]
            if kind in ("hello", "heartbeat", "digest"):
                other_tree = msg.get("tree") != self.tree_digest
                if other_tree and not mate.other_tree:
                    self.stats["rejected_tree"] += 1
                    log.warning("%s: %s runs a different task tree; ignoring it", self.robot, sender)
                    if mate.alive:
                        mate.alive = False
                        self._emit(EventKind.PEER_GONE, peer=sender, reason="runs a different task tree")
                mate.other_tree = other_tree
            if mate.other_tree:
                continue
            self._heard(mate, msg)
            handler = getattr(self, f"_on_{kind}", None)
            if handler is not None:
                handler(sender, msg)

    def _heard(self, mate: Teammate, msg: dict) -> None:
        mate.last_heard = self.wall_clock()
        incarnation = msg.get("incarnation")
        if incarnation is not None and incarnation != mate.incarnation:
            if mate.incarnation != -1:
                # The teammate restarted: whatever its old process held is void.
                log.info("%s: %s restarted (incarnation %s)", self.robot, mate.name, incarnation)
                self._emit(EventKind.PEER_BACK, peer=mate.name, reason=f"restarted (incarnation {incarnation})")
                self._apply(self.claims.peer_gone(mate.name))
            mate.incarnation = incarnation
        if not mate.alive:
            log.info("%s: %s is back", self.robot, mate.name)
            mate.alive = True
            self._emit(EventKind.PEER_BACK, peer=mate.name, reason="heard again")

    def _on_hello(self, sender: str, msg: dict) -> None:
        # Answer with our digest so a (re)joining robot learns what is done before it takes anything.
        # (Not with a heartbeat too: a robot that lacks our digest answers a heartbeat with a hello, so
        # with the digest lost the two would ping-pong; the periodic heartbeat says we are formed.)
        self.link.send(self._digest(), to=sender)

    def _on_heartbeat(self, sender: str, msg: dict) -> None:
        mate = self.team[sender]
        mate.busy = bool(msg.get("busy"))
        mate.complete = bool(msg.get("complete"))
        mate.formed = bool(msg.get("formed"))
        if not mate.synced:
            # Our hello may have gone out before its socket was up: ask again, it answers with a digest.
            self.link.send(self._hello(), to=sender)

    def _on_claim(self, sender: str, msg: dict) -> None:
        if not self.begun and self.formed:
            # Formed and about to begin (teammates begin within milliseconds of each other, not at one
            # instant): answer when this robot begins, on the activation it begins with. Answered now,
            # before it could judge the claim, it would grant it whatever its own priority, and which
            # of two free robots takes a step would depend on which began first.
            self._claims_before_begin.append((sender, msg))
            return
        node, claim = msg["node"], msg["claim"]
        after = tuple(a for a in msg.get("after", ()) if a in self.leaves)
        at = self._judged_at(msg.get("at")) if after else None
        if self._closer_for(node, sender, msg["potential"], after, at):
            # We are free and this is our own best step, and we rank higher for it: the claimant
            # (typically a robot that just finished nearby work) should not take it from us.
            self._deny(sender, node, claim, f"{self.robot} is free and closer")
            self.stats["closer"] += 1
            self._try_claim(self.wall_clock(), after, None, at)
            return
        granted_before = (sender, claim) in self.claims.holds
        answer, events = self.claims.on_claim(sender, node, claim, msg["potential"])
        if answer.kind == "deny":
            self._deny(sender, node, claim, answer.reason)
        else:
            self.link.send({"type": "grant", "node": node, "claim": claim, "to": sender}, to=sender)
            if not granted_before:  # a resent claim gets the same answer again, but one event
                self._emit(EventKind.GRANT, self.leaves.get(node), peer=sender, claim=claim)
        self._apply(events)

    def _on_reserve(self, sender: str, msg: dict) -> None:
        """A claim on the step the sender will take once the leaves ``after`` are done: answered as a
        claim (the rule does not look at when a leaf may start); ``after`` and ``at`` only let a free
        teammate judge, as the claimant did, whether it is closer."""
        self._on_claim(sender, msg)

    def _judged_at(self, at: float | None) -> float | None:
        """The team time to judge a teammate's reservation for: the time it was chosen for, when that
        is ahead by no more than a reservation's lead and a claim's timeout (wall time); else now.

        Judged as of now, a free robot would count the claimant as free already and plan itself a
        sooner end than the claimant could, and take steps the claimant was the better robot for. The
        bound keeps a teammate's far-off or garbled time from deciding anything.
        """
        now = self.team_clock.now()
        if at is None or at <= now:
            return None
        limit = self.params.reserve_lead_s + self.params.claim_timeout_s
        return at if self.team_clock.wall_for(at - now) <= limit else None

    def _deny(self, claimant: str, node: str, claim: int, reason: str) -> None:
        self.link.send({"type": "deny", "node": node, "claim": claim, "to": claimant, "reason": reason},
                       to=claimant)
        if (claimant, claim) not in self._denied:
            self._denied.add((claimant, claim))
            self._emit(EventKind.DENY, self.leaves.get(node), node=node, peer=claimant, claim=claim,
                       reason=reason)

    def _on_grant(self, sender: str, msg: dict) -> None:
        if msg.get("to") == self.robot:
            self._apply(self.claims.on_grant(sender, msg["claim"]))

    def _on_deny(self, sender: str, msg: dict) -> None:
        if msg.get("to") == self.robot:
            self._apply(self.claims.on_deny(sender, msg["claim"], msg.get("reason", "")))

    def _on_release(self, sender: str, msg: dict) -> None:
        self.claims.on_release(sender, msg["claim"])
        self._claims_before_begin = [(s, m) for s, m in self._claims_before_begin
                                     if not (s == sender and m["claim"] == msg["claim"])]

    def _on_done(self, sender: str, msg: dict) -> None:
        self._peer_done(sender, msg["node"])

    def _peer_done(self, robot: str, node: str) -> None:
        """A teammate says ``robot`` finished ``node`` (its 'done', a digest, a paper-mode 'states').

        With a world, the 'done' is believed only when the world shows the step's effect: a 'done' it
        contradicts (a lost process's last word, a peer with a stolen key) leaves the step open. The
        world may lag the teammate by a pose message, so the 'done' is checked again each cycle for
        ``done_grace_s`` before it is refused (counted, logged, a PEER_DONE_REFUSED event); a later
        'done' or digest is checked anew.
        """
        leaf = self.leaves.get(node)
        if leaf is None or node in self.claims.done:
            self._apply(self.claims.on_done(robot, node))
            return
        if self.world is not None:
            answer = self.world.is_done(leaf)
            if not answer:
                pending = self._unconfirmed.get(node)
                if pending is None or pending[0] != robot:
                    self._unconfirmed[node] = (robot, self.wall_clock(), False)
                return
            self._unconfirmed.pop(node, None)
        self._apply(self.claims.on_done(robot, node))
        self._emit(EventKind.PEER_DONE, leaf, peer=robot)

    def _recheck_dones(self, now: float) -> None:
        """Teammates' 'done's the world did not show yet: believed once it does, refused after the grace."""
        for node, (robot, since, refused) in list(self._unconfirmed.items()):
            leaf = self.leaves[node]
            if node in self.claims.done:
                del self._unconfirmed[node]
                continue
            answer = self.world.is_done(leaf)
            if answer:
                del self._unconfirmed[node]
                self._apply(self.claims.on_done(robot, node))
                self._emit(EventKind.PEER_DONE, leaf, peer=robot)
            elif not refused and now - since >= self.params.done_grace_s:
                self._unconfirmed[node] = (robot, since, True)
                self.stats["done_refused"] += 1
                reason = getattr(answer, "reason", "") or "the world does not show it done"
                log.warning("%s: %s says it finished %s, but %s; the step stays open", self.robot, robot,
                            leaf.label, reason)
                self._emit(EventKind.PEER_DONE_REFUSED, leaf, peer=robot, reason=reason)

    def _on_states(self, sender: str, msg: dict) -> None:
        """The paper's traffic mode: every node's state. What it adds to the claims is what is done."""
        for status in msg["nodes"]:
            if status["done"] and status["owner"] == sender and status["node"] in self.leaves:
                self._peer_done(sender, status["node"])

    def _synced(self) -> bool:
        """Take nothing before every live teammate's digest is in (a restarted robot learns what is done).

        A teammate that never answers is presumed gone after the lease, so this cannot block for ever.
        """
        return all(mate.synced for mate in self.team.values() if mate.alive)

    def _on_digest(self, sender: str, msg: dict) -> None:
        self.team[sender].synced = True
        for node, robot in msg.get("done", []):
            self._peer_done(robot, node)
        held = {claim for _node, claim in msg.get("held", [])}
        self.claims.on_digest(sender, held, msg.get("last_claim", -1))

    # --- claims and work ------------------------------------------------------------------------
    def _live_peers(self) -> set[str]:
        return {name for name, mate in self.team.items() if mate.alive}

    def _closer_for(self, node: str, claimant: str, potential: float, after: tuple[str, ...] = (),
                    at: float | None = None) -> bool:
        """Free, synced, claiming nothing, and what our allocation rule would claim is ``node`` or a rival
        of it (another branch of an OR above both), with a priority that outranks the claimant's.

        So which of two free robots gets a step, or an OR's branch, is decided by the claims' priorities
        and not by whose claim went out first: the activation is first brought up to the team clock, so
        a robot whose loop has not yet cycled this period judges with the levels its cycle would have.
        A reservation is judged as its claimant chose it: with the leaves ``after`` counted as done, for
        team time ``at``.
        """
        if self.busy or self.claims.own is not None or self.complete or not self._synced():
            return False
        if not self.begun:
            return False  # not begun: it takes nothing yet, so it stands in no one's way
        if self.claims.blocked(node) is not None:
            return False
        # Refreshed when a period is due *or the claim book changed since the last refresh*: a 'done'
        # handled in the same batch as this claim (the claimant finished the step before, and claims
        # the next at once) must be in the tree's flags, and the step it allowed spread the period under
        # way, as the claimant's was. (Otherwise the tree is as fresh as it can be: skip the work, since
        # every free teammate does this for every claim.)
        due = self._due_cycles()
        if due or self._book_key() != self._refreshed_for:
            self._refresh_tree(cycles=due)
        choice = self._choose_as_if(after, None, at) if after else self._choose()
        return choice is not None and node in self.claims.conflicts[choice.leaf.id] and (
            Priority.of(choice.potential, self.robot) > Priority.of(potential, claimant))

    def _held(self) -> dict[str, str]:
        return {hold.node: hold.robot for hold in self.claims.holds.values()}

    def _able(self, leaf: Behaviour) -> bool:
        """This robot could do the open leaf at all, allowed by the tree now or not (potentials are
        computed only for the allowed ones, so they cannot say)."""
        state = leaf.state
        return (not (state.peer_done or state.peer_active) and self.can_do(leaf)
                and self.failures.get(leaf.id, 0) < self.params.max_attempts
                and self.claims.blocked(leaf.id) is None
                and self._world_blocked.get(leaf.id, -math.inf) <= self.wall_clock())

    def _choose(self) -> Choice | None:
        """The allocation rule's pick among the candidates, and the priority to claim it with."""
        candidates = [leaf for leaf in activation.candidates(self.tree, self.params.activation)
                      if leaf.state.activation_potential > 0.0]
        able = frozenset(leaf.id for leaf in self.tree.leaves if self._able(leaf))
        when = self._choice_time if self._choice_time is not None else self.team_clock.now()
        return self.allocator.choose(allocation.View(
            when, self.wall_clock(), self._gripper(),
            tuple(sorted(self._live_peers())),
            self.claims.done, self._held(), tuple(candidates), able))

    def _gripper(self) -> tuple:
        return self._position if self._position is not None else tuple(self.executor.gripper_position())

    def _choose_as_if(self, after: tuple[str, ...], position: tuple | None = None,
                      at: float | None = None) -> Choice | None:
        """What the allocation rule would pick once the leaves ``after`` are done (and, if given, with the
        gripper at ``position`` and the activation spread up to team time ``at``, for which a look-ahead
        plans): the choice of a reservation, made on the tree's state and then undone.

        The periods up to ``at`` are spread with the leaves ``after`` allows, as the robot's first
        cycle after its step ends would spread the periods it slept through (at least the period under
        way, as :meth:`_period_in_progress` gives a step a 'done' just allowed). Everything a refresh
        writes (the leaves' and goals' state, the allowed set, the spread clock, the OR detours) is put
        back afterwards, so the robot's own view is as if nothing was asked.
        """
        nodes = self.tree.nodes
        names = [f.name for f in dataclass_fields(nodes[0].state)]
        saved_states = [tuple(getattr(n.state, name) for name in names) for n in nodes]
        saved_taken = [n.taken for n in nodes]
        saved = (self.running, self.claims.done, self._allowed, self._allowed_at_spread, self._spread_at,
                 self._detours, self._detours_key, self._refreshed_for, self._team_flags, self._flags_running,
                 self._position, self._choice_time)
        try:
            self.running = None  # potentials are computed for a free robot
            self.claims.done = {**self.claims.done,
                                **{leaf: self.claims.holder_of(leaf) or self.robot for leaf in after}}
            self._position, self._choice_time = position, at  # a plan is made for when the robot is free
            periods = 0
            if at is not None and self._spread_at is not None:
                periods = int((at - self._spread_at) * self.params.loop_hz + 1e-6)
            self._refresh_tree(cycles=max(1, periods))
            return self._choose()
        finally:
            (self.running, self.claims.done, self._allowed, self._allowed_at_spread, self._spread_at,
             self._detours, self._detours_key, self._refreshed_for, self._team_flags, self._flags_running,
             self._position, self._choice_time) = saved
            for node, values, taken in zip(nodes, saved_states, saved_taken, strict=True):
                for name, value in zip(names, values, strict=True):
                    setattr(node.state, name, value)
                node.taken = taken

    def _try_claim(self, now: float, after: tuple[str, ...] = (), position: tuple | None = None,
                   at: float | None = None) -> None:
        """Claim the allocation rule's pick; with ``after``, its pick once those leaves are done (a
        reservation, judged from ``position`` at team time ``at`` if given)."""
        choice = self._choose_as_if(after, position, at) if after else self._choose()
        if choice is None or not self._world_allows(choice.leaf):
            return
        leaf, potential = choice.leaf, choice.potential
        self._claim_counter += 1
        claim_id = self.incarnation * 1000 + self._claim_counter
        own = self.claims.start_claim(leaf, claim_id, potential, self._live_peers(), now, after=after,
                                      at=at if after else None)
        self.stats["claims"] += 1
        if after:
            self.stats["reservations"] += 1
        self._claim_sent_at = now
        self._emit(EventKind.CLAIM, leaf, claim=claim_id,
                   reason=f"reserved, after {', '.join(self.leaves[a].label for a in after)}" if after else "")
        self.link.send(self._claim_msg(own))
        if own.won:
            self._start(own)

    def _may_reserve(self) -> bool:
        """Busy, with no claim in flight, no reservation looked for yet for this step, and synced.

        Unsynced, this robot claims nothing (``_synced``); without the check ``_wait`` would wake at the
        lead and spin until the missing digest arrived.
        """
        running = self.claims.running
        return (self.params.reserve_lead_s > 0.0 and running is not None and self.claims.own is None
                and self._reserved_for != running.claim and not self.complete
                and getattr(self.executor, "position_at_end", None) is not None and self._synced())

    def _reservation_due(self) -> bool:
        """The running step ends within ``reserve_lead_s`` of wall time, as the executor predicts."""
        if not self._may_reserve():
            return False
        ends = getattr(self.executor, "ends_at", None)
        ends_at = ends() if ends is not None else None
        return ends_at is not None and (
            self.team_clock.wall_for(ends_at - self.team_clock.now()) <= self.params.reserve_lead_s)

    def _try_reserve(self, now: float) -> None:
        """Claim the step this robot will take once its running one is done, from where that one ends."""
        running = self.claims.running
        self._reserved_for = running.claim
        end = self.executor.position_at_end()
        ends_at = self.executor.ends_at()
        if end is not None and ends_at is not None:
            self._try_claim(now, (running.node,), tuple(end), ends_at)

    def _reservation_expires(self, own: OwnClaim) -> float:
        """Wall time after which a won reservation the tree still does not allow is given up."""
        return own.since + self.params.claim_timeout_s + self.params.reserve_lead_s

    def _allowed_now(self, leaf: Behaviour) -> bool:
        """Every goal above ``leaf`` allows it, on the claim book as it is now (asked only when free)."""
        self._refresh_tree()
        return leaf.id in self._allowed

    def _start_reserved(self, now: float) -> None:
        """Start a won reservation once the robot is free and the tree allows its leaf; give it up if what
        it waited for will not come (a leaf of ``after`` failed, or it outlasted its time)."""
        own = self.claims.own
        if own is None or not own.won or self.busy:
            return
        if self._allowed_now(self.leaves[own.node]):
            self._start(own)
            return
        stalled = [a for a in own.after if a not in self.claims.done and self.claims.holder_of(a) is None]
        if stalled or now > self._reservation_expires(own):
            reason = (f"{self.leaves[stalled[0]].label} did not finish" if stalled
                      else "the tree did not allow it in time")
            self._give_up_claim(self.claims.drop_own(), f"reservation given up: {reason}")

    def _claim_msg(self, own: OwnClaim) -> dict:
        if own.after:
            return {"type": "reserve", "node": own.node, "claim": own.claim, "potential": own.priority.potential,
                    "after": list(own.after), "at": own.at if own.at is not None else self.team_clock.now()}
        return {"type": "claim", "node": own.node, "claim": own.claim, "potential": own.priority.potential}

    def _apply(self, events: ClaimEvents) -> None:
        if events.lost is not None:
            self._give_up_claim(events.lost, events.lost_reason)
        if events.won is not None:
            self._start(events.won)

    def _give_up_claim(self, own: OwnClaim | None, reason: str) -> None:
        if own is None:
            return
        self.stats["lost"] += 1
        leaf = self.leaves[own.node]
        # Someone else works in this part of the tree: cool the leaf so the robot looks elsewhere.
        leaf.state.activation_level = 0.0
        self._emit(EventKind.LOST, leaf, claim=own.claim, reason=reason)
        self.link.send({"type": "release", "node": own.node, "claim": own.claim})
        log.debug("%s: claim on %s given up: %s", self.robot, leaf.label, reason)

    def _world_allows(self, leaf: Behaviour) -> bool:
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
            return self._no_rival_branch_in_the_world(leaf)
        reason = getattr(answer, "reason", "") or "the world says it may not start"
        if self.world.is_done(leaf):
            self._done_in_the_world(leaf, reason)
            return False
        log.info("%s: %s may not start now: %s", self.robot, leaf.label, reason)
        self._hold_back(leaf)
        return False

    def _no_rival_branch_in_the_world(self, leaf: Behaviour) -> bool:
        """No leaf of another branch of an OR above ``leaf`` is done or under way in the world.

        The claim rule keeps two OR branches apart among robots that hear each other; across a partition
        longer than the lease each side may pick its own branch. The world shows the other side's choice:
        a rival leaf done there is done (WORLD_DONE, so the OR is decided), one under way holds ``leaf``
        back, and either way ``leaf`` does not start.
        """
        for other_id in sorted(self.claims.conflicts[leaf.id] - {leaf.id}):
            other = self.leaves[other_id]
            if other.state.done or other_id in self.claims.done:
                continue
            done = self.world.is_done(other)
            if done:
                self._done_in_the_world(other, getattr(done, "reason", "") or "its effect is there")
                self._hold_back(leaf)
                return False
            busy = self.world.under_way(other)
            if busy:
                log.info("%s: %s may not start now: %s, of another branch, is under way (%s)", self.robot,
                         leaf.label, other.label, getattr(busy, "reason", ""))
                self._hold_back(leaf)
                return False
        return True

    def _done_in_the_world(self, leaf: Behaviour, reason: str) -> None:
        """The world shows ``leaf``'s effect: it is done, by whoever did it; the team hears so."""
        self.stats["world_done"] += 1
        log.warning("%s: %s is already done in the world (%s); not doing it again", self.robot, leaf.label, reason)
        self._emit(EventKind.WORLD_DONE, leaf, reason=reason)
        leaf.state.done = True
        self.claims.finish(leaf.id, self.robot)
        self._claim_counter += 1
        self.link.send({"type": "done", "node": leaf.id, "claim": self.incarnation * 1000 + self._claim_counter})
        self._refresh_tree()

    def _hold_back(self, leaf: Behaviour) -> None:
        """Not claimed again for ``world_retry_s``: the world said no, so look elsewhere meanwhile."""
        self.stats["world_blocked"] += 1
        self._world_blocked[leaf.id] = self.wall_clock() + self.params.world_retry_s
        leaf.state.activation_level = 0.0

    def _start(self, own: OwnClaim) -> None:
        leaf = self.leaves[own.node]
        if self.busy or (own.after and not self._allowed_now(leaf)):
            return  # a won reservation: started by _start_reserved when free and allowed
        if not self._world_allows(leaf):
            self.claims.drop_own()
            if leaf.id not in self.claims.done:  # not done after all: let the teammates' holds go
                self.link.send({"type": "release", "node": own.node, "claim": own.claim})
            self._emit(EventKind.LOST, leaf, claim=own.claim, reason="the world says it may not start")
            return
        refusal = self.executor.start(leaf, self.place_of(leaf))
        if refusal:  # the world's own arbitration (two robots on one object at one instant): nothing moved
            # Counted, so a refusal the precondition cannot foresee (out of reach, say) ends after
            # max_attempts like a failure; not an execution on record, since no arm moved.
            self.failures[leaf.id] = self.failures.get(leaf.id, 0) + 1
            self.claims.drop_own()
            self.link.send({"type": "release", "node": own.node, "claim": own.claim})
            self._emit(EventKind.LOST, leaf, claim=own.claim, reason=f"the world refused the start: {refusal}")
            self._hold_back(leaf)
            log.warning("%s: the world refused to start %s (%s)", self.robot, leaf.label, refusal)
            return
        self.stats["won"] += 1
        self.claims.begin_running()
        self.running = leaf
        leaf.state.active = True
        # After the executor began, so a refused start is never on record as an attempt; a crash between
        # the two leaves the motion in the world, whose effect the team checks before redoing the step.
        self._emit(EventKind.START, leaf, claim=own.claim)
        log.info("%s: started %s", self.robot, leaf.label)
        self._refresh_tree()

    def _poll_behaviour(self) -> None:
        if self.running is None:
            return
        result = self.executor.poll()
        if result is None:
            return
        leaf, own = self.running, self.claims.running
        assert own is not None
        # On record before teammates hear of it: a crash after this line loses nothing.
        if result.success:
            self._emit(EventKind.DONE, leaf, claim=own.claim)
        else:
            self._emit(EventKind.FAILED, leaf, claim=own.claim, reason=result.reason)
        self.running = None
        leaf.state.active = False
        self.claims.end_running()
        if result.success:
            leaf.state.done = True
            self.claims.finish(leaf.id, self.robot)
            # A reserved next step starts before the team hears of this one: the 'done' wakes every
            # teammate at once, and on a few cores the start would then wait its turn behind them.
            self._start_reserved(self.wall_clock())
            self.link.send({"type": "done", "node": leaf.id, "claim": own.claim})
            log.info("%s: finished %s", self.robot, leaf.label)
        elif not result.counts_as_attempt:  # stopped from outside: the leaf's attempts are untouched
            self.link.send({"type": "release", "node": leaf.id, "claim": own.claim})
            log.warning("%s: %s was stopped from outside (%s); not counted as an attempt", self.robot,
                        leaf.label, result.reason)
        else:
            self.failures[leaf.id] = self.failures.get(leaf.id, 0) + 1
            self.link.send({"type": "release", "node": leaf.id, "claim": own.claim})
            log.warning("%s: %s failed (%s), try %d of %d", self.robot, leaf.label, result.reason,
                        self.failures[leaf.id], self.params.max_attempts)
        self._refresh_tree()

    # --- tree state -----------------------------------------------------------------------------
    def _leaf_potential(self, leaf: Behaviour) -> float:
        if leaf.id not in self._allowed:
            return 0.0  # not allowed now: nothing above would pass its potential on
        if not self.can_do(leaf) or self.failures.get(leaf.id, 0) >= self.params.max_attempts:
            return 0.0
        if self.claims.blocked(leaf.id) is not None:
            return 0.0
        if self._world_blocked and self._world_blocked.get(leaf.id, -math.inf) > self.wall_clock():
            return 0.0
        potential = self.potential(leaf, self.executor.gripper_position())
        detour = self._detours.get(leaf.id, 0.0)
        if potential <= 0.0 or detour == 0.0:
            return potential
        return 1.0 / (1.0 / potential + detour)  # the branch's extra work, added to this leaf's cost

    def _due_cycles(self) -> int:
        """Loop periods of team time since activation last spread: what this step must spread.

        Activation moves per period of *team* time, not per call: a loop that fell behind (a loaded
        machine, a sim running many times faster than real time) spreads the periods it missed, and
        one woken early spreads none, so the curves per simulated second do not depend on the pace.
        """
        period = 1.0 / self.params.loop_hz
        now = self.team_clock.now()
        if self._spread_at is None:
            self._spread_at = now - period
        due = max(0, int((now - self._spread_at) / period + 1e-6))
        self._spread_at += due * period
        return due

    def _spread(self, cycles: int) -> None:
        """``cycles`` periods of activation: one by one, or for many at once in closed form.

        Between two cycles the allowed children do not change, so each node receives the same inflow
        every period and its level after k periods is ``keep^k * level + inflow * (1 - keep^k) / (1 -
        keep)``: the same levels as k spreads, for the cost of one (a robot that slept through a long
        behaviour catches up without a burst).
        """
        params = self.params.activation
        if cycles <= SPREAD_ONE_BY_ONE:
            for _ in range(cycles):
                activation.spread_activation(self.tree, params, self.root_inflow)
            return
        nodes = self.tree.nodes
        before = [node.state.activation_level for node in nodes]
        for node in nodes:
            node.state.activation_level = 0.0
        activation.spread_activation(self.tree, params, self.root_inflow)  # levels are now the inflows
        keep = 1.0 - params.falloff
        kept = keep ** cycles
        gained = cycles if keep == 1.0 else (1.0 - kept) / (1.0 - keep)
        for node, level in zip(nodes, before, strict=True):
            node.state.activation_level = level * kept + node.state.activation_level * gained

    def _book_key(self) -> tuple:
        """What of the claim book the tree's flags are made from: what is done, and the holds."""
        return (len(self.claims.done), frozenset(self.claims.holds),
                tuple((c.node, c.won) for c in self.claims.mine()))

    def _refresh_tree(self, cycles: int = 0) -> None:
        """Team flags from the claim book, goals, potentials; then ``cycles`` periods of spreading.

        Potentials are computed only while the robot is free (a busy robot takes nothing, and its
        potentials would be stale by the time it is free, when they are computed again) and only for
        the leaves every goal above allows now; the OR detours only when the team's flags changed.
        """
        self._refreshed_for = self._book_key()
        activation.refresh_goals(self.tree, self._refresh_team_flags())
        if not self.busy:
            self._allowed = activation.allowed_leaves(self.tree)
            if self.work is not None:
                key = tuple((leaf.state.peer_done, leaf.state.peer_active) for leaf in self.tree.leaves)
                if key != self._detours_key:
                    self._detours, self._detours_key = activation.or_detours(self.tree, self.work), key
            activation.update_potentials(self.tree, self._leaf_potential)
            if not cycles and self._allowed - self._allowed_at_spread:
                cycles = self._period_in_progress()
        self._spread(cycles)
        if cycles:
            self._allowed_at_spread = self._allowed

    def _refresh_team_flags(self) -> list[Behaviour] | None:
        """The leaves' team flags (``peer_done``, ``peer_active``, ``owner``) from the claim book; the
        leaves whose flags changed, this robot's starting or stopping one included (None: every leaf's
        were set, at the first refresh).

        A leaf's flags are a function of the book (who finished it, who holds it), so only a leaf the
        book names now or named at the last refresh can have changed: the cost is that of the book,
        not of the tree, and the goals are derived again only above what changed.
        """
        book = self.claims
        flags = {node: (False, True, robot) for node, robot in book.holders().items()}
        flags.update((node, (True, False, robot)) for node, robot in book.done.items())
        before, running = self._team_flags, self.running
        self._team_flags, running_before, self._flags_running = flags, self._flags_running, running
        if before is None:
            for leaf in self.tree.leaves:
                leaf.state.peer_done, leaf.state.peer_active, leaf.state.owner = flags.get(leaf.id, _UNFLAGGED)
            return None
        changed = []
        for node in flags.keys() | before.keys():
            now = flags.get(node, _UNFLAGGED)
            leaf = self.leaves.get(node)
            if leaf is not None and now != before.get(node, _UNFLAGGED):
                leaf.state.peer_done, leaf.state.peer_active, leaf.state.owner = now
                changed.append(leaf)
        if running is not running_before:  # its 'active' flag, which the goals above derive theirs from
            changed += [leaf for leaf in (running, running_before) if leaf is not None]
        return changed

    def _period_in_progress(self) -> int:
        """The spread of the period under way, taken now rather than at its end (1), or 0 if taken already.

        A step that a 'done' has just allowed gets activation only from the next spread; waiting for the
        period's end to spread would add up to a period to every decision that follows a finished step.
        A free robot spreads the period under way at once instead, and its end spreads nothing, so the
        levels keep to one spread per period of team time, at most one period ahead.
        """
        if self._spread_at is None or self._spread_at > self.team_clock.now():
            return 0
        self._spread_at += 1.0 / self.params.loop_hz
        return 1

    # --- outgoing -------------------------------------------------------------------------------
    def _hello(self) -> dict:
        return {"type": "hello", "tree": self.tree_digest, "incarnation": self.incarnation}

    def _heartbeat(self) -> dict:
        return {"type": "heartbeat", "tree": self.tree_digest, "incarnation": self.incarnation,
                "busy": self.busy, "complete": self.complete, "formed": self.formed}

    def _digest(self) -> dict:
        return {
            "type": "digest",
            "tree": self.tree_digest,
            "done": [[node, robot] for node, robot in sorted(self.claims.done.items())],
            "held": [[own.node, own.claim] for own in self.claims.mine()],
            "last_claim": self.incarnation * 1000 + self._claim_counter,
        }

    def _state_msg(self, leaf) -> dict:
        s = leaf.state
        return {"node": leaf.id, "level": s.activation_level, "potential": s.activation_potential,
                "active": s.active, "done": s.done, "owner": s.owner or ""}

    def _announce(self, now: float) -> None:
        if self._send_heartbeat_if_due(now) and self.complete:
            # Teammates still at work may have missed a 'done': give them the full picture.
            for mate in self.team.values():
                if mate.alive and not mate.complete:
                    self.link.send(self._digest(), to=mate.name)
        self._send_digest_if_due()
        if self.params.traffic == "paper":
            # The published scheme: every node's full state to every peer, every cycle (in messages
            # of at most STATES_PER_MESSAGE nodes, to stay under the wire format's size limit).
            nodes = self.tree.nodes
            for start in range(0, len(nodes), STATES_PER_MESSAGE):
                chunk = nodes[start:start + STATES_PER_MESSAGE]
                self.link.send({"type": "states", "nodes": [self._state_msg(n) for n in chunk]})

    def _send_heartbeat_if_due(self, now: float, interval_s: float | None = None) -> bool:
        """A heartbeat if ``interval_s`` (default ``heartbeat_s``) has passed since the last; True if sent."""
        if now - self._last_heartbeat < (self.params.heartbeat_s if interval_s is None else interval_s):
            return False
        self._last_heartbeat = now
        self.link.send(self._heartbeat())
        return True

    def _send_digest_if_due(self, interval_s: float | None = None) -> None:
        now = self.wall_clock()
        if now - self._last_digest >= (self.params.digest_s if interval_s is None else interval_s):
            self._last_digest = now
            self.link.send(self._digest())

    def _check_liveness(self, now: float) -> None:
        if self.params.on_silence == "wait":
            return  # a silent teammate keeps its claims and is still asked: nothing is ever done twice
        for mate in self.team.values():
            if mate.alive and now - mate.last_heard > self.params.lease_s:
                mate.alive = False
                if mate.complete:  # it knew the task was done: it left, as it should
                    log.info("%s: %s has left (task complete)", self.robot, mate.name)
                else:
                    log.warning("%s: %s silent for %.2f s, presumed gone; its claims are released",
                                self.robot, mate.name, now - mate.last_heard)
                reason = "left, task complete" if mate.complete else f"silent for {now - mate.last_heard:.2f} s"
                self._emit(EventKind.PEER_GONE, peer=mate.name, reason=reason)
                self._apply(self.claims.peer_gone(mate.name))

    # --- events ---------------------------------------------------------------------------------
    def _emit(self, kind: EventKind, leaf: Behaviour | None = None, *, node: str = "", peer: str = "",
              claim: int = 0, reason: str = "") -> None:
        if self.on_event is None:
            return
        self.on_event(Event(self.team_clock.now(), self.robot, kind, node=leaf.id if leaf is not None else node,
                            label=leaf.label if leaf is not None else "", peer=peer, claim=claim, reason=reason))
