"""This robot's copy of the shared task tree, kept in step with its claim book and the team clock.

Every robot holds the whole tree. What it knows of the team (who finished or holds each leaf) is in its
:class:`~multi_robot_task_tree.robot.claims.ClaimBook`; a refresh writes that onto the tree's nodes and
lets :mod:`~multi_robot_task_tree.tree.activation` derive the rest: the goals' flags, the potentials,
the OR detours, and the activation levels for the loop periods of team time that passed.

A refresh is the loop's main cost on large trees, so :class:`LocalTree` keeps what lets it skip work
without changing a result (docs/benchmarks.md, section 1; ``test/test_controller.py`` checks every
refresh against the whole derivation):

* the leaves' team flags are set only for the leaves the book names now or named last time, and the
  goals derived only above those that changed;
* potentials are computed only while the robot is free, and only for the leaves every goal above
  allows now; the OR detours only when the team's flags changed;
* activation spreads once per period of team time, several periods at once in closed form.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from ..tree import activation
from ..tree.nodes import STATE_FIELDS, Behaviour, TaskTree
from .claims import ClaimBook
from .clocks import TeamClock
from .tuning import ControllerParams

# Periods of spreading done one by one; beyond this many, in closed form (the same levels, in one pass).
SPREAD_ONE_BY_ONE = 3
# A leaf's team flags (peer_done, peer_active, owner) when no one has finished or holds it.
_UNFLAGGED = (False, False, "")


class LocalTree:
    """The tree as this robot sees it, and the caches that make a refresh cost what changed.

    ``potential_of(leaf)``: this robot's potential for a leaf the tree allows (0 where it may not take
    it); ``work(leaf)``: a robot-independent estimate of a leaf's work, with which OR branches are
    weighed whole (None: leaves alone).
    """

    def __init__(self, tree: TaskTree, claims: ClaimBook, params: ControllerParams, team_clock: TeamClock, *,
                 potential_of: Callable[[Behaviour], float], work: Callable[[Behaviour], float] | None = None):
        self.tree, self.claims, self.params, self.team_clock = tree, claims, params, team_clock
        self.potential_of, self.work = potential_of, work
        self.leaves = {leaf.id: leaf for leaf in tree.leaves}
        self.root_inflow = activation.root_inflow(tree, params.activation)
        self.allowed: set[str] = set()  # leaves every goal above allows now (potentials only for these)
        self.spread_at: float | None = None  # team time up to which activation has been spread (None: not begun)
        self._allowed_at_spread: set[str] = set()  # the allowed leaves when activation last spread
        self._detours: dict[str, float] = {}
        self._detours_key: tuple | None = None  # the team flags the OR detours were computed for
        self._refreshed_for: tuple | None = None  # the claim book's _book_key at the last refresh
        self._team_flags: dict[str, tuple] | None = None  # leaf -> its team flags at the last refresh, if any set
        self._flags_running: Behaviour | None = None  # the running leaf at the last refresh

    # --- what the loop asks -----------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """The whole task is done on the team, as far as this robot knows."""
        return self.tree.root.state.peer_done

    @property
    def begun(self) -> bool:
        """Activation has begun to spread (the robot began, or cycled)."""
        return self.spread_at is not None

    @property
    def stale(self) -> bool:
        """The claim book changed since the last refresh (a 'done' or a hold handled since)."""
        return self._book_key() != self._refreshed_for

    def rising(self) -> bool:
        """Some leaf the tree allows has a potential: it may still rise to the threshold."""
        return any(self.leaves[leaf].state.activation_potential > 0.0 for leaf in self.allowed)

    def allows_now(self, leaf: Behaviour) -> bool:
        """Every goal above ``leaf`` allows it, on the claim book as it is now (asked only when free)."""
        self.refresh()
        return leaf.id in self.allowed

    def begin(self) -> None:
        """Start spreading: the first refresh with :meth:`due_cycles` spreads one period."""
        self.spread_at = self.team_clock.now() - self.params.period

    def due_cycles(self) -> int:
        """Loop periods of team time since activation last spread: what this step must spread.

        Activation moves per period of *team* time, not per call: a loop that fell behind (a loaded
        machine, a sim running many times faster than real time) spreads the periods it missed, and
        one woken early spreads none, so the curves per simulated second do not depend on the pace.
        """
        period = self.params.period
        now = self.team_clock.now()
        if self.spread_at is None:
            self.spread_at = now - period
        due = max(0, int((now - self.spread_at) / period + 1e-6))
        self.spread_at += due * period
        return due

    def periods_until(self, at: float | None) -> int:
        """Whole periods from the last spread to team time ``at`` (0 without one or before beginning)."""
        if at is None or self.spread_at is None:
            return 0
        return int((at - self.spread_at) * self.params.loop_hz + 1e-6)

    # --- the refresh --------------------------------------------------------------------------------
    def refresh(self, cycles: int = 0, *, free: bool = False) -> None:
        """Team flags from the claim book, goals, potentials; then ``cycles`` periods of spreading.

        Potentials are computed only while the robot is free (a busy robot takes nothing, and its
        potentials would be stale by the time it is free, when they are computed again) and only for
        the leaves every goal above allows now; the OR detours only when the team's flags changed.
        ``free``: as if this robot ran nothing (the choice of a reservation, made before its step ends).
        """
        running = None if free or self.claims.running is None else self.leaves[self.claims.running.node]
        self._refreshed_for = self._book_key()
        activation.refresh_goals(self.tree, self._refresh_team_flags(running))
        if running is None:
            self.allowed = activation.allowed_leaves(self.tree)
            if self.work is not None:
                key = tuple((leaf.state.peer_done, leaf.state.peer_active) for leaf in self.tree.leaves)
                if key != self._detours_key:
                    self._detours, self._detours_key = activation.or_detours(self.tree, self.work), key
            activation.update_potentials(self.tree, self._leaf_potential)
            if not cycles and self.allowed - self._allowed_at_spread:
                cycles = self._period_in_progress()
        self._spread(cycles)
        if cycles:
            self._allowed_at_spread = self.allowed

    def _leaf_potential(self, leaf: Behaviour) -> float:
        if leaf.id not in self.allowed:
            return 0.0  # not allowed now: nothing above would pass its potential on
        potential = self.potential_of(leaf)
        detour = self._detours.get(leaf.id, 0.0)
        if potential <= 0.0 or detour == 0.0:
            return potential
        return 1.0 / (1.0 / potential + detour)  # the branch's extra work, added to this leaf's cost

    def _book_key(self) -> tuple:
        """What of the claim book the tree's flags are made from: what is done, and the holds."""
        return (len(self.claims.done), frozenset(self.claims.holds),
                tuple((c.node, c.won) for c in self.claims.mine()))

    def _refresh_team_flags(self, running: Behaviour | None) -> list[Behaviour] | None:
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
        before = self._team_flags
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
        if self.spread_at is None or self.spread_at > self.team_clock.now():
            return 0
        self.spread_at += self.params.period
        return 1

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

    # --- a question asked as if --------------------------------------------------------------------
    @contextmanager
    def hypothetical(self) -> Iterator[None]:
        """Whatever a refresh writes inside is put back on leaving: the nodes' state and ``taken``, the
        allowed set, the spread clock, the OR detours and the flag caches. So a choice can be made on
        the tree as it would be (a reservation's, with its step counted as done) and the robot's own
        view stays as if nothing was asked."""
        nodes = self.tree.nodes
        saved_states = [tuple(getattr(n.state, name) for name in STATE_FIELDS) for n in nodes]
        saved_taken = [n.taken for n in nodes]
        saved = (self.allowed, self._allowed_at_spread, self.spread_at, self._detours, self._detours_key,
                 self._refreshed_for, self._team_flags, self._flags_running)
        try:
            yield
        finally:
            (self.allowed, self._allowed_at_spread, self.spread_at, self._detours, self._detours_key,
             self._refreshed_for, self._team_flags, self._flags_running) = saved
            for node, values, taken in zip(nodes, saved_states, saved_taken, strict=True):
                for name, value in zip(STATE_FIELDS, values, strict=True):
                    setattr(node.state, name, value)
                node.taken = taken

