"""One robot's controller: the update loop and the work mutex, wiring the parts that decide.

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

Each of those is one part's job, and the controller holds the parts together:

* :class:`~.teammates.Roster`: teammates, heartbeats, the lease, incarnations, forming the team;
* :class:`~.local_tree.LocalTree`: the tree's state from the claim book, refreshed incrementally;
* :class:`~.reservations.Reservations`: the allocation rule's choice now or as if (a reservation);
* :class:`~.negotiation.Negotiation`: claims out, teammates' claims answered;
* :class:`~.done_news.DoneNews`: teammates' 'done's, believed as the world shows them;
* :class:`~.world_gate.WorldGate`: the world asked before a step starts.

Each message type of the wire format has exactly one handler in :attr:`Controller.handlers`, checked
against :data:`~multi_robot_task_tree.peers.wire.SCHEMA` when the controller starts.

The controller knows nothing of ROS or sockets: it talks through a ``link`` with ``send(msg, to=None)``
and ``poll(timeout_s) -> list[dict]`` (a :class:`~multi_robot_task_tree.peers.transport.PeerTransport`
in practice, which delivers only messages that passed the wire's checks), runs work through a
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

from ..behaviours.base import BehaviourExecutor, Point
from ..peers import wire
from ..tree.nodes import Behaviour, TaskTree
from .allocation import Allocator
from .claims import ClaimBook, ClaimIds, OwnClaim
from .clocks import TeamClock
from .done_news import DoneNews
from .events import Event, EventKind
from .local_tree import LocalTree
from .negotiation import Negotiation
from .reservations import Reservations
from .teammates import Link, Roster, Teammate
from .tuning import SILENCE_POLICIES, TRAFFIC_MODES, ControllerParams
from .world_gate import WorldCheck, WorldGate

__all__ = ["Controller", "ControllerParams", "Link", "SILENCE_POLICIES", "TRAFFIC_MODES", "WorldCheck"]

log = logging.getLogger("multi_robot_task_tree.robot")

STATES_PER_MESSAGE = 200  # a node's status is ~150 bytes of JSON, ~275 at most: 200 stay under the 64 KiB limit
# Messages after which a free robot decides at once, not at the next tick: they can open a step (a
# denied claim, a released or finished leaf, a digest's dones). Not 'states' or 'claim': a cycle sends
# them, so waking on them would set two robots cycling each other as fast as they can.
DECISIVE = frozenset({"deny", "release", "done", "digest"})
STATS = ("claims", "won", "lost", "timeouts", "rejected_tree", "closer", "ticks", "late_ticks", "world_blocked",
         "world_done", "done_refused", "reservations")  # the counters of Controller.stats, in its order

Handler = Callable[[str, dict], None]
"""A message handler: ``(sender, message)``, the message checked by the wire format already."""


class Controller:
    """The per-robot decision loop over a shared task tree.

    ``potential(leaf, gripper)``: this robot's potential for a leaf from where its gripper is;
    ``place_of(leaf)``: where the leaf's object goes; ``can_do(leaf)``: whether this robot may do it at
    all; ``work(leaf)``: a robot-independent estimate of a leaf's work (e.g. metres from object to
    place), in the units of 1 / potential, with which OR alternatives are weighed by their whole branch;
    ``world``: asked before a step starts and before a teammate's 'done' is believed (None: the messages
    alone decide, as in the published implementation); ``on_event``: every Event, as it happens (the
    journal, the ROS topic); ``allocator``: the seam to the allocation rule, told the team's state every
    cycle and asked when free.
    """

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
        self.robot, self.tree, self.link, self._executor, self._world = robot, tree, link, executor, world
        self.potential, self.place_of, self.can_do = potential, place_of, can_do
        self.params = params or ControllerParams()
        self.allocator = self.params.allocator_for(allocator)
        self.on_event = on_event
        self.team_clock, self.wall_clock = team_clock, wall_clock
        self.incarnation = incarnation if incarnation is not None else int(time.time() * 1000)
        self.tree_digest = tree.digest()
        self.claims = ClaimBook(robot, tree)
        self.ids = ClaimIds(self.incarnation)
        self.failures: dict[str, int] = {}  # leaf id -> failed tries of this robot
        self.cycle = 0
        self.stats = dict.fromkeys(STATS, 0)
        self._build_parts(teammates, work)
        self.handlers: dict[str, Handler] = {
            "hello": self.roster.on_hello, "heartbeat": self.roster.on_heartbeat, "digest": self._on_digest,
            "claim": self.negotiation.on_claim, "reserve": self.negotiation.on_claim,
            "grant": self.negotiation.on_grant, "deny": self.negotiation.on_deny,
            "release": self.negotiation.on_release, "done": self.done_news.on_done,
            "states": self.done_news.on_states,
        }
        wire.check_handlers(self.handlers)
        self.link.send(self.roster.hello())

    def _build_parts(self, teammates: list[str], work: Callable[[Behaviour], float] | None) -> None:
        """The parts, each given what it reads and the callbacks by which it acts on the others."""
        common = {"params": self.params, "emit": self._emit, "stats": self.stats, "wall_clock": self.wall_clock}
        self.roster = Roster(self.robot, teammates, link=self.link, tree_digest=self.tree_digest, ids=self.ids,
                             claims=self.claims, status=self, on_gone=self._teammate_gone, **common)
        self.team: dict[str, Teammate] = self.roster.members
        self.local = LocalTree(self.tree, self.claims, self.params, self.team_clock,
                               potential_of=self._potential_of, work=work)
        self.leaves = self.local.leaves
        self.gate = WorldGate(self.robot, self._world, self.claims, self.ids, self.leaves, link=self.link,
                              refresh=self.local.refresh, **common)
        self.reservations = Reservations(self.robot, self.local, self.claims, self.allocator, self.roster,
                                         self.params, self._executor, self.team_clock, self.wall_clock,
                                         may_take=self._may_take)
        self.negotiation = Negotiation(self.robot, self.claims, self.ids, self.local, choice=self.reservations,
                                       gate=self.gate, roster=self.roster, link=self.link,
                                       team_clock=self.team_clock, on_won=self._start, **common)
        self.done_news = DoneNews(self.robot, self.claims, self.leaves, self._world,
                                  apply=self.negotiation.apply, **common)

    # --- what the robot is ----------------------------------------------------------------------
    @property
    def executor(self) -> BehaviourExecutor:  # given at construction (the parts hold it too): read-only
        return self._executor

    @property
    def world(self) -> WorldCheck | None:  # given at construction (the parts hold it too): read-only
        return self._world

    @property
    def complete(self) -> bool:
        """The whole task is done on the team, as far as this robot knows."""
        return self.local.complete

    @property
    def running(self) -> Behaviour | None:
        """The leaf whose behaviour runs: this robot holds the work mutex (its claim: ``claims.running``)."""
        own = self.claims.running
        return None if own is None else self.leaves[own.node]

    @property
    def busy(self) -> bool:
        return self.claims.running is not None

    @property
    def finished(self) -> bool:
        """Done here, and every live teammate knows the task is done too: the robot may leave.

        Leaving earlier could strand a teammate that missed a 'done' (it would presume the leavers
        gone and redo their steps), so a complete robot stays and repeats its digest until then.
        """
        return self.complete and not self.busy and self.roster.all_complete

    @property
    def begun(self) -> bool:
        """In the run: :meth:`begin` was called (it starts the spreading of activation)."""
        return self.local.begun

    @property
    def formed(self) -> bool:
        """This robot has every teammate's digest, or is in the run already (what its heartbeat says)."""
        return self.roster.formed

    @property
    def team_formed(self) -> bool:
        """This robot and every teammate say they are formed: the team may begin."""
        return self.roster.team_formed

    # --- before and after the run ---------------------------------------------------------------
    def keep_alive(self, timeout_s: float = 0.0) -> None:
        """Before the run starts: answer teammates and send heartbeats, but take nothing."""
        self.handle(self.link.poll(timeout_s))
        self.roster.send_heartbeat_if_due(self.wall_clock())

    def form_team(self, timeout_s: float) -> bool:
        """Before the run: hellos and digests until the team is formed (:meth:`Roster.form_team`)."""
        return self.roster.form_team(timeout_s, self.keep_alive)

    def remember_done(self, labels: set[str]) -> None:
        """Leaves this robot finished in an earlier life (its journal): done, and told in its digests."""
        for leaf in self.tree.leaves:
            if leaf.label in labels:
                leaf.state.done = True
                self.claims.finish(leaf.id, self.robot)

    def begin(self) -> None:
        """Start the run: every teammate gets a full lease from now, heard from yet or not."""
        self.roster.begin(self.wall_clock())
        self.local.begin()  # the first step spreads once
        self._emit(EventKind.BEGIN)
        self.negotiation.answer_waiting()

    def end(self, reason: str) -> None:
        """Leave the run: INTERRUPTED if a behaviour is under way, END, and a last heartbeat.

        ``reason`` says why ("complete", "stopped", "timeout"). The caller stops the behaviour itself
        (an executor may or may not be able to cancel it); the heartbeat tells teammates whether the
        task is complete, so they do not wait a lease for a robot that left as it should.
        """
        own = self.claims.running
        if own is not None:
            self._emit(EventKind.INTERRUPTED, self.leaves[own.node], claim=own.claim, reason=reason)
        self._emit(EventKind.END, reason=reason)
        self.link.send(self.roster.heartbeat())

    # --- the loop -------------------------------------------------------------------------------
    def step(self) -> None:
        """One update cycle: what has arrived, then :meth:`cycle_once`."""
        self.handle(self.link.poll(0.0))
        self.cycle_once()

    def cycle_once(self) -> None:
        """One update cycle on what has been handled so far (``run`` handles messages as they arrive)."""
        now = self.wall_clock()
        self.cycle += 1
        self.roster.check_liveness(now)
        if self.done_news.unconfirmed:
            self.done_news.recheck(now)
        self._poll_behaviour()
        self.local.refresh(cycles=self.local.due_cycles())
        self.allocator.observe(self.team_clock.now(), self.claims.done, self.claims.granted())
        self.negotiation.follow_up(now)
        self._start_reserved(now)
        if self.claims.own is None and not self.complete and self.roster.synced:
            if not self.busy:
                self.negotiation.try_claim(now)
            elif self.reservations.due() and (reservation := self.reservations.next_reservation()) is not None:
                self.negotiation.try_claim(now, *reservation)
        self._announce(now)

    def run(self, should_stop: Callable[[], bool], after_step: Callable[[], None] | None = None, *,
            every_period: bool = False) -> None:
        """The update loop, from :meth:`begin` until ``should_stop()``.

        It cycles at ``params.loop_hz`` of team time while there is something to decide (a leaf's level
        rising towards the threshold, a behaviour whose end only polling shows) and otherwise sleeps
        until the next message or the next deadline: a heartbeat, the digest, a lease running out, a
        claim to resend or give up, the behaviour's end when the executor knows it (``ends_at()``).
        Messages are answered as they arrive; one that may open a step (a done, a release, a deny...)
        makes a free robot decide at once. Activation keeps to team time whatever the pace (see
        :meth:`LocalTree.due_cycles`). ``every_period``: cycle every period regardless (the ROS node,
        which publishes the tree's state each cycle). ``after_step`` runs after every cycle.
        """
        self.begin()
        clock = self.team_clock
        period = self.params.period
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
            ends = getattr(self._executor, "ends_at", None) if self.busy else None
            ends_at = ends() if ends is not None else None
            due = [t for t in (tick, ends_at) if t is not None]
            team_left = min(due) - clock.now() if due else math.inf
            wall_left = self._next_deadline() - self.wall_clock()
            if ends_at is not None and self.reservations.may_reserve():
                wall_left = min(wall_left, clock.wall_for(ends_at - clock.now()) - self.params.reserve_lead_s)
            if team_left <= 0 or wall_left <= 0:
                return
            messages = self.link.poll(min(wall_left, clock.wall_for(team_left)))
            if not messages:
                continue
            due = self.local.due_cycles()
            if due:
                self.local.refresh(cycles=due)  # the periods that passed, on what was known then
            self.handle(messages)
            # The allocation rule times teammates' steps from when their holds were first seen.
            self.allocator.observe(clock.now(), self.claims.done, self.claims.granted())
            self._start_reserved(self.wall_clock())  # a 'done' may have allowed what this robot reserved
            if (not self.busy and self.claims.own is None and not self.complete
                    and any(m["type"] in DECISIVE for m in messages)):
                return

    def _deciding(self) -> bool:
        """Whether the next period's cycle may decide something that no message or deadline will announce."""
        if self.params.traffic == "paper":
            return True  # its 'states' every cycle are the published scheme's defining cost
        if self.busy:
            return getattr(self._executor, "ends_at", None) is None  # only polling shows when it ends
        if self.claims.own is not None or self.complete or not self.roster.synced:
            return False  # answers, dones and digests arrive as messages (a reservation: the 'done')
        # Free, and nothing over the threshold (else it would have claimed): a leaf it may take is
        # still on its way up, or nothing can change until a teammate says something.
        return self.local.rising()

    def _next_deadline(self) -> float:
        """The wall time of the next thing due: heartbeat, digest, a lease, a claim's resend or timeout, a
        won reservation's expiry, a leaf the world held back, a 'done' the world may show any moment."""
        due = self.roster.deadlines() + self.negotiation.deadlines()
        own = self.claims.own
        if own is not None and own.won and not self.busy:
            due.append(self.reservations.expires(own))
        now = self.wall_clock()
        due += self.gate.deadlines(now)
        if self.done_news.unconfirmed:
            due.append(now + self.params.period)  # look each period
        return min(due)

    def _announce(self, now: float) -> None:
        self.roster.announce(now)
        if self.params.traffic == "paper":
            # The published scheme: every node's full state to every peer, every cycle (in messages
            # of at most STATES_PER_MESSAGE nodes, to stay under the wire format's size limit).
            nodes = self.tree.nodes
            for start in range(0, len(nodes), STATES_PER_MESSAGE):
                chunk = nodes[start:start + STATES_PER_MESSAGE]
                self.link.send(wire.states([wire.node_status(n.id, n.state) for n in chunk]))

    # --- incoming -------------------------------------------------------------------------------
    def handle(self, messages: list[dict]) -> None:
        """Hand each teammate's message to its type's handler (others' are dropped by the roster)."""
        for msg in messages:
            sender = msg.get("robot")
            if self.roster.admit(sender, msg):
                self.handlers[msg["type"]](sender, msg)

    def _on_digest(self, sender: str, msg: dict) -> None:
        self.roster.mark_synced(sender)
        self.done_news.hear_digest(msg.get("done", []))
        held = {claim for _node, claim in msg.get("held", [])}
        self.claims.on_digest(sender, held, msg.get("last_claim", -1))

    def _teammate_gone(self, name: str) -> None:
        """A teammate presumed gone or restarted: its holds end, and a claim waiting only for it is won."""
        self.negotiation.apply(self.claims.peer_gone(name))

    # --- work -----------------------------------------------------------------------------------
    def _may_take(self, leaf: Behaviour) -> bool:
        """This robot could take ``leaf``, the tree's order aside: it can do it, has tries left, no claim
        blocks it, and the world does not hold it back."""
        return (self.can_do(leaf) and self.failures.get(leaf.id, 0) < self.params.max_attempts
                and self.claims.blocked(leaf.id) is None and not self.gate.held_back(leaf))

    def _potential_of(self, leaf: Behaviour) -> float:
        """This robot's potential for an allowed leaf, from where its gripper is; 0 if it may not take it."""
        return self.potential(leaf, self._executor.gripper_position()) if self._may_take(leaf) else 0.0

    def _start_reserved(self, now: float) -> None:
        """Start a won reservation once the robot is free and the tree allows its leaf; give it up if what
        it waited for will not come (a leaf of ``after`` failed, or it outlasted its time)."""
        own = self.claims.own
        if own is None or not own.won or self.busy:
            return
        if self.local.allows_now(self.leaves[own.node]):
            self._start(own)
            return
        reason = self.reservations.reason_to_give_up(own, now)
        if reason is not None:
            self.negotiation.give_up(self.claims.drop_own(), f"reservation given up: {reason}")

    def _start(self, own: OwnClaim) -> None:
        """A won claim: take the mutex and start the behaviour, unless the world says no (LOST)."""
        leaf = self.leaves[own.node]
        if self.busy or (own.after and not self.local.allows_now(leaf)):
            return  # a won reservation: started by _start_reserved when free and allowed
        if not self.gate.allows(leaf):
            self.claims.drop_own()
            if leaf.id not in self.claims.done:  # not done after all: let the teammates' holds go
                self.link.send(wire.release(own.node, own.claim))
            self._emit(EventKind.LOST, leaf, claim=own.claim, reason="the world says it may not start")
            return
        refusal = self._executor.start(leaf, self.place_of(leaf))
        if refusal:  # the world's own arbitration (two robots on one object at one instant): nothing moved
            # Counted, so a refusal the precondition cannot foresee (out of reach, say) ends after
            # max_attempts like a failure; not an execution on record, since no arm moved.
            self.failures[leaf.id] = self.failures.get(leaf.id, 0) + 1
            self.claims.drop_own()
            self.link.send(wire.release(own.node, own.claim))
            self._emit(EventKind.LOST, leaf, claim=own.claim, reason=f"the world refused the start: {refusal}")
            self.gate.hold_back(leaf)
            log.warning("%s: the world refused to start %s (%s)", self.robot, leaf.label, refusal)
            return
        self.stats["won"] += 1
        self.claims.begin_running()
        leaf.state.active = True
        # After the executor began, so a refused start is never on record as an attempt; a crash between
        # the two leaves the motion in the world, whose effect the team checks before redoing the step.
        self._emit(EventKind.START, leaf, claim=own.claim)
        log.info("%s: started %s", self.robot, leaf.label)
        self.local.refresh()

    def _poll_behaviour(self) -> None:
        own = self.claims.running
        if own is None:
            return
        result = self._executor.poll()
        if result is None:
            return
        leaf = self.leaves[own.node]
        # On record before teammates hear of it: a crash after this line loses nothing.
        if result.success:
            self._emit(EventKind.DONE, leaf, claim=own.claim)
        else:
            self._emit(EventKind.FAILED, leaf, claim=own.claim, reason=result.reason)
        leaf.state.active = False
        self.claims.end_running()
        if result.success:
            leaf.state.done = True
            self.claims.finish(leaf.id, self.robot)
            # A reserved next step starts before the team hears of this one: the 'done' wakes every
            # teammate at once, and on a few cores the start would then wait its turn behind them.
            self._start_reserved(self.wall_clock())
            self.link.send(wire.done(leaf.id, own.claim))
            log.info("%s: finished %s", self.robot, leaf.label)
        elif not result.counts_as_attempt:  # stopped from outside: the leaf's attempts are untouched
            self.link.send(wire.release(leaf.id, own.claim))
            log.warning("%s: %s was stopped from outside (%s); not counted as an attempt", self.robot,
                        leaf.label, result.reason)
        else:
            self.failures[leaf.id] = self.failures.get(leaf.id, 0) + 1
            self.link.send(wire.release(leaf.id, own.claim))
            log.warning("%s: %s failed (%s), try %d of %d", self.robot, leaf.label, result.reason,
                        self.failures[leaf.id], self.params.max_attempts)
        self.local.refresh()

    # --- events ---------------------------------------------------------------------------------
    def _emit(self, kind: EventKind, leaf: Behaviour | None = None, *, node: str = "", peer: str = "",
              claim: int = 0, reason: str = "") -> None:
        if self.on_event is None:
            return
        self.on_event(Event(self.team_clock.now(), self.robot, kind, node=leaf.id if leaf is not None else node,
                            label=leaf.label if leaf is not None else "", peer=peer, claim=claim, reason=reason))
