"""What this robot claims next: the allocation rule's choice now, or as if its running step were done.

A free robot claims the step its allocation rule (:mod:`~multi_robot_task_tree.robot.allocation`)
picks from the tree as it is. A robot whose step ends within ``reserve_lead_s`` claims its next step
before it is free (a *reservation*, docs/claims.md rule 6), so the claim's round trip overlaps the end of
its work: it chooses as it would once free, with the running step counted as done, its gripper where
the step leaves it and the activation spread up to the step's end. That *as-if choice* is made on the
tree itself and then undone (:meth:`LocalTree.hypothetical`).

The same choice judges a teammate's claim: a free robot whose own choice is the claimed step (or a rival
of it) and outranks the claimant denies the claim and takes the step itself ("closer"). A teammate's
reservation is judged as its claimant chose it: with its ``after`` leaves done, for its time ``at``.
"""

from __future__ import annotations

from collections.abc import Callable

from ..behaviours.base import BehaviourExecutor
from ..tree import activation
from ..tree.nodes import Behaviour
from . import allocation
from .allocation import Allocator, Choice
from .claims import ClaimBook, OwnClaim, Priority
from .clocks import TeamClock
from .local_tree import LocalTree
from .teammates import Roster
from .tuning import ControllerParams


class Reservations:
    """The choice of this robot's next step, now or ahead of time, and how long a won reservation waits.

    ``may_take(leaf)``: this robot could take the open leaf at all, whether the tree allows it now or not
    (it can do it, has tries left, no claim blocks it, the world does not hold it back).
    """

    def __init__(self, robot: str, tree: LocalTree, claims: ClaimBook, allocator: Allocator, roster: Roster,
                 params: ControllerParams, executor: BehaviourExecutor, team_clock: TeamClock,
                 wall_clock: Callable[[], float], *, may_take: Callable[[Behaviour], bool]):
        self.robot, self.tree, self.claims, self.allocator, self.roster = robot, tree, claims, allocator, roster
        self.params, self.executor, self.team_clock, self.wall_clock = params, executor, team_clock, wall_clock
        self.may_take = may_take
        self._reserved_for: int | None = None  # the running claim a reservation was looked for (once each)
        self._position: tuple | None = None  # the gripper position a choice is made from (None: the executor's)
        self._choice_time: float | None = None  # the team time a choice is made for (None: now)

    # --- the choice -------------------------------------------------------------------------------
    def choose(self, after: tuple[str, ...] = (), position: tuple | None = None,
               at: float | None = None) -> Choice | None:
        """The allocation rule's pick now; with ``after``, its pick once those leaves are done (with the
        gripper at ``position`` and the activation spread up to team time ``at``, if given)."""
        return self._choose_as_if(after, position, at) if after else self._choose()

    def _choose(self) -> Choice | None:
        """The allocation rule's pick among the candidates, and the priority to claim it with."""
        tree = self.tree.tree
        candidates = [leaf for leaf in activation.candidates(tree, self.params.activation)
                      if leaf.state.activation_potential > 0.0]
        able = frozenset(leaf.id for leaf in tree.leaves if not (leaf.state.peer_done or leaf.state.peer_active)
                         and self.may_take(leaf))
        when = self._choice_time if self._choice_time is not None else self.team_clock.now()
        gripper = self._position if self._position is not None else tuple(self.executor.gripper_position())
        return self.allocator.choose(allocation.View(
            when, self.wall_clock(), gripper, tuple(sorted(self.roster.live())),
            self.claims.done, self.claims.granted(), tuple(candidates), able))

    def _choose_as_if(self, after: tuple[str, ...], position: tuple | None, at: float | None) -> Choice | None:
        """The choice of a reservation, made on the tree's state and then undone.

        The periods up to ``at`` are spread with the leaves ``after`` allows, as the robot's first
        cycle after its step ends would spread the periods it slept through (at least the period under
        way, as a step a 'done' just allowed gets). Everything the refresh writes is put back afterwards,
        and so are the book's done steps, so the robot's own view is as if nothing was asked.
        """
        book = self.claims
        saved = (book.done, self._position, self._choice_time)
        try:
            with self.tree.hypothetical():
                book.done = {**book.done, **{leaf: book.holder_of(leaf) or self.robot for leaf in after}}
                self._position, self._choice_time = position, at  # a plan is made for when the robot is free
                self.tree.refresh(cycles=max(1, self.tree.periods_until(at)), free=True)
                return self._choose()
        finally:
            book.done, self._position, self._choice_time = saved

    # --- a teammate's claim, judged ---------------------------------------------------------------
    def outranks(self, node: str, claimant: str, potential: float, after: tuple[str, ...] = (),
                 at: float | None = None) -> bool:
        """Free, synced, claiming nothing, and what our allocation rule would claim is ``node`` or a rival
        of it (another branch of an OR above both), with a priority that outranks the claimant's.

        So which of two free robots gets a step, or an OR's branch, is decided by the claims' priorities
        and not by whose claim went out first: the activation is first brought up to the team clock, so
        a robot whose loop has not yet cycled this period judges with the levels its cycle would have.
        A reservation is judged as its claimant chose it: with the leaves ``after`` counted as done, for
        team time ``at``.
        """
        book = self.claims
        if book.running is not None or book.own is not None or self.tree.complete or not self.roster.synced:
            return False
        if not self.tree.begun:
            return False  # not begun: it takes nothing yet, so it stands in no one's way
        if book.blocked(node) is not None:
            return False
        # Refreshed when a period is due *or the claim book changed since the last refresh*: a 'done'
        # handled in the same batch as this claim (the claimant finished the step before, and claims
        # the next at once) must be in the tree's flags, and the step it allowed spread the period under
        # way, as the claimant's was. (Otherwise the tree is as fresh as it can be: skip the work, since
        # every free teammate does this for every claim.)
        due = self.tree.due_cycles()
        if due or self.tree.stale:
            self.tree.refresh(cycles=due)
        choice = self.choose(after, None, at)
        return choice is not None and node in book.conflicts[choice.leaf.id] and (
            Priority.of(choice.potential, self.robot) > Priority.of(potential, claimant))

    def judged_at(self, at: float | None) -> float | None:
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

    # --- this robot's own reservation -------------------------------------------------------------
    def may_reserve(self) -> bool:
        """Busy, with no claim in flight, no reservation looked for yet for this step, and synced.

        Unsynced, this robot claims nothing (:attr:`Roster.synced`); without the check the loop would
        wake at the lead and spin until the missing digest arrived.
        """
        running = self.claims.running
        return (self.params.reserve_lead_s > 0.0 and running is not None and self.claims.own is None
                and self._reserved_for != running.claim and not self.tree.complete
                and getattr(self.executor, "position_at_end", None) is not None and self.roster.synced)

    def due(self) -> bool:
        """The running step ends within ``reserve_lead_s`` of wall time, as the executor predicts."""
        if not self.may_reserve():
            return False
        ends = getattr(self.executor, "ends_at", None)
        ends_at = ends() if ends is not None else None
        return ends_at is not None and (
            self.team_clock.wall_for(ends_at - self.team_clock.now()) <= self.params.reserve_lead_s)

    def next_reservation(self) -> tuple[tuple[str, ...], tuple, float] | None:
        """What to reserve from: the running step (``after``), where it leaves the gripper and when it
        ends; looked for once per running step. None if the executor cannot say."""
        running = self.claims.running
        assert running is not None
        self._reserved_for = running.claim
        end = self.executor.position_at_end()
        ends_at = self.executor.ends_at()
        if end is None or ends_at is None:
            return None
        return (running.node,), tuple(end), ends_at

    def expires(self, own: OwnClaim) -> float:
        """Wall time after which a won reservation the tree still does not allow is given up."""
        return own.since + self.params.claim_timeout_s + self.params.reserve_lead_s

    def reason_to_give_up(self, own: OwnClaim, now: float) -> str | None:
        """Why a won reservation the tree does not allow yet will not come to start, or None while it may:
        a leaf of ``after`` failed (no one finished or holds it), or it outlasted its time."""
        book = self.claims
        stalled = [a for a in own.after if a not in book.done and book.holder_of(a) is None]
        if stalled:
            return f"{self.tree.leaves[stalled[0]].label} did not finish"
        if now > self.expires(own):
            return "the tree did not allow it in time"
        return None
