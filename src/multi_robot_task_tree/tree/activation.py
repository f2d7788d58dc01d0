"""How activation moves down the tree and potential moves up.

Each update cycle, on each robot:

1. :func:`refresh_goals` derives the goal nodes' ``done`` / ``active`` flags from the leaves, whose
   team-wide flags (``peer_done``, ``peer_active``) the controller has just set from what it knows.
2. :func:`update_potentials` computes potentials bottom-up: a leaf asks the robot's cost function,
   AND takes the mean of its open children, THEN its current child, OR its best child (0 once any
   child is taken anywhere on the team).
3. :func:`spread_activation` lets every node's level fall off (``level *= 1 - falloff``) and then adds
   the activation its parent passes on this cycle: the root receives ``root_activation``; THEN passes
   all of its inflow to its first unfinished child, AND splits it evenly among its unfinished children,
   OR gives it to every child until one is taken, and then only to that one.
4. :func:`candidates` lists the leaves whose level is over the threshold and whose precondition holds
   now, i.e. every goal above them allows them.

What a goal does with its children at each step is its kind's rule (:mod:`.goals`); the functions here
only walk the tree in the right order and ask each node.

Levels accumulate: a node keeps part of last cycle's level and adds this cycle's inflow, so a leaf deep
under wide AND nodes (whose share per cycle is below the threshold) still crosses it after a few cycles,
while a node its parent no longer feeds cools down and drops out.

Everything here is a plain function of the tree and the parameters: no clocks, no sockets, no rospy.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from .nodes import Behaviour, Node, TaskTree


@dataclass
class ActivationParams:
    """The published implementation's constants, as defaults."""

    root_activation: float = 1.0  # inflow the root receives every cycle (at least; see scale_to_tree)
    falloff: float = 0.02  # level *= (1 - falloff) each cycle (0.98 in the paper's code)
    threshold: float = 0.1  # a leaf over this level may be taken
    # Raise the root's inflow so the thinnest leaf (its share of the inflow split by every AND above
    # it) crosses the threshold within a few cycles: with wide ANDs, a fixed inflow of 1.0 leaves some
    # leaves below threshold * falloff for ever. Levels scale uniformly, so no choice changes.
    scale_to_tree: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.falloff < 1.0:
            raise ValueError(f"falloff must be in [0, 1), got {self.falloff}")
        if self.threshold < 0.0 or self.root_activation <= 0.0:
            raise ValueError("threshold must be >= 0 and root_activation > 0")


def root_inflow(tree: TaskTree, params: ActivationParams) -> float:
    """The inflow the root gets each cycle: ``root_activation``, raised for trees whose goals split it.

    The thinnest leaf's share is what is left of an inflow of 1 after every goal above it shared it
    among all its children (AND: 1 / width); with the root fed ``threshold / (2 * share)`` it crosses
    the threshold in about two cycles, as a leaf under one AND of two does with the paper's inflow of 1.0.
    """
    if not params.scale_to_tree:
        return params.root_activation
    share: dict[int, float] = {tree.root.index: 1.0}
    thinnest = 1.0
    for node in tree.nodes:  # pre-order: parents first
        mine = share[node.index]
        if node.is_leaf:
            thinnest = min(thinnest, mine)
            continue
        for child in node.children:
            share[child.index] = node.share(mine, len(node.children))
    return max(params.root_activation, params.threshold / (2.0 * thinnest))


def refresh_goals(tree: TaskTree, changed: Iterable[Behaviour] | None = None) -> None:
    """Derive the goal nodes' flags from their children, bottom-up.

    A goal is done when its kind says its children complete it (THEN/AND: all, OR: one); it is active
    (peer_active) when any child is; ``taken`` marks a subtree any leaf of which was taken, which is
    what closes the other branches of an OR.

    ``changed``: the leaves whose flags (``peer_done``, ``peer_active``, ``active``) changed since the
    last refresh, when the caller knows them; then only the goals above those leaves are derived again,
    and a goal whose flags come out unchanged does not make its parent's derived again. A goal's flags
    are a function of its children's alone, so the rest of the tree is as a whole refresh would leave
    it, provided every change since the last refresh is among ``changed``. None (the default): every
    goal.
    """
    if changed is None:
        for node in reversed(tree.nodes):
            _derive(node)
        return
    nodes, pending, seen = tree.nodes, [], set()
    for leaf in changed:
        _derive(leaf)
        if leaf.parent is not None:
            heapq.heappush(pending, -leaf.parent.index)
    while pending:  # deepest first: a child's pre-order index is above its parent's
        index = -heapq.heappop(pending)
        if index in seen:
            continue
        seen.add(index)
        node = nodes[index]
        state = node.state
        before = (state.peer_done, state.peer_active, state.active, node.taken)
        _derive(node)
        if node.parent is not None and before != (state.peer_done, state.peer_active, state.active, node.taken):
            heapq.heappush(pending, -node.parent.index)


def _derive(node: Node) -> None:
    """One node's derived flags: a leaf's ``taken``; a goal's flags from its children's."""
    if node.is_leaf:
        node.taken = node.state.peer_active or node.state.peer_done
        return
    children = node.children
    complete = node.complete([c.state.peer_done for c in children])
    node.state.peer_done = node.state.done = complete
    node.state.peer_active = any(c.state.peer_active for c in children) and not complete
    node.state.active = any(c.state.active for c in children)
    node.taken = any(c.taken for c in children)


def allowed_children(node: Node) -> list[Node]:
    """The children ``node`` lets work on now (its precondition for each child); none for a leaf."""
    return [] if node.is_leaf else node.allowed_children()


def allowed_leaves(tree: TaskTree) -> set[str]:
    """Ids of the leaves whose every goal above allows them now (their precondition holds), in one walk
    down from the root rather than a :func:`precondition` per leaf."""
    allowed, todo = set(), [tree.root]
    while todo:
        node = todo.pop()
        if node.is_leaf:
            allowed.add(node.id)
        else:
            todo.extend(allowed_children(node))
    return allowed


def precondition(leaf: Node) -> bool:
    """True when every goal above ``leaf`` allows the path down to it right now."""
    child = leaf
    for parent in child.ancestors():
        if child not in parent.allowed_children():
            return False
        child = parent
    return True


def over_threshold(level: float, threshold: float) -> bool:
    """A level that lets a leaf be taken (and that the analysis draws as active): strictly over."""
    return level > threshold


def update_potentials(tree: TaskTree, leaf_potential: Callable[[Behaviour], float]) -> None:
    """Compute activation potentials bottom-up; each goal combines its allowed children's as its kind says.

    ``leaf_potential`` is the robot's cost model for an open leaf it could take (e.g. inverse gripper
    distance); leaves that are done, taken by anyone, or outside the robot's abilities score 0 (the
    callable decides the last).
    """
    for node in reversed(tree.nodes):
        state = node.state
        if isinstance(node, Behaviour):
            open_leaf = not (state.peer_done or state.peer_active)
            state.activation_potential = leaf_potential(node) if open_leaf else 0.0
            continue
        allowed = node.allowed_children()
        state.activation_potential = node.potential(allowed) if allowed else 0.0


def spread_activation(tree: TaskTree, params: ActivationParams, root: float | None = None) -> None:
    """One cycle of falloff plus top-down spreading (pre-order, so parents go first).

    ``root``: the root's inflow this cycle (default ``params.root_activation``; the controller passes
    :func:`root_inflow`, computed once per tree).
    """
    keep = 1.0 - params.falloff
    inflow: dict[int, float] = {tree.root.index: params.root_activation if root is None else root}
    for node in tree.nodes:
        received = inflow.pop(node.index, 0.0)
        node.state.activation_level = node.state.activation_level * keep + received
        if node.is_leaf or received == 0.0:
            continue
        allowed = node.allowed_children()
        if not allowed:
            continue
        share = node.share(received, len(allowed))
        for child in allowed:
            inflow[child.index] = share


def candidates(tree: TaskTree, params: ActivationParams) -> list[Behaviour]:
    """Open leaves over the threshold whose precondition holds, in pre-order."""
    return [
        leaf
        for leaf in tree.leaves
        if over_threshold(leaf.state.activation_level, params.threshold)
        and not (leaf.state.peer_done or leaf.state.peer_active)
        and precondition(leaf)
    ]


def or_detours(tree: TaskTree, leaf_work: Callable[[Behaviour], float]) -> dict[str, float]:
    """For each leaf under a goal still choosing among its children (an open OR), the extra work its
    branch costs over that goal's cheapest branch.

    The paper's OR takes its best child's potential, so the branch whose *first* step is nearest wins
    even when the branch is much longer than another. Charging a leaf its branch's extra work (the
    branch's open steps' ``leaf_work`` combined as each goal says: summed, an OR counting its cheapest
    child) lets the cheapest alternative win instead. Leaves outside open ORs get no entry.
    """
    work: dict[int, float] = {}
    for node in reversed(tree.nodes):
        if node.state.peer_done:
            work[node.index] = 0.0
        elif isinstance(node, Behaviour):
            work[node.index] = leaf_work(node)
        else:
            work[node.index] = node.work([work[c.index] for c in node.children])
    detours: dict[str, float] = {}
    for node in tree.nodes:
        if node.is_leaf:
            continue
        extras = node.detours([work[c.index] for c in node.children])
        for child, extra in zip(node.children, extras, strict=False):
            if extra > 0.0:
                for leaf in child.leaves():
                    detours[leaf.id] = detours.get(leaf.id, 0.0) + extra
    return detours


def best_candidate(leaves: list[Behaviour]) -> Behaviour | None:
    """The leaf with the highest potential; ties go to the earliest in pre-order on every robot."""
    best: Behaviour | None = None
    for leaf in leaves:  # pre-order, so a strict '>' keeps the first of equals
        if leaf.state.activation_potential > 0.0 and (
            best is None or leaf.state.activation_potential > best.state.activation_potential
        ):
            best = leaf
    return best
