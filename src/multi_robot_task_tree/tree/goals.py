"""The goal kinds (THEN, AND, OR), each with its rules, and the registry of task-file keywords.

A kind is one :class:`~multi_robot_task_tree.tree.nodes.Goal` subclass registered with
:func:`register`: the loader then accepts its keyword in task files, messages naming it rebuild into it
(:func:`node_from`), and activation, claims, the timeline checks, the planners and the views use its
rules without knowing its name. The rules as the published implementation has them:

* THEN: children in order; all of its activation goes to its first unfinished child.
* AND: all children, in any order and in parallel across robots; its activation is split evenly.
* OR: exactly one child; every child is fed until one is taken anywhere on the team, then only that one.
"""

from __future__ import annotations

from collections.abc import Sequence

from .nodes import Behaviour, Goal, Node

GOAL_KINDS: dict[str, type[Goal]] = {}  # task-file keyword -> kind, in registration order


def register(kind: type[Goal]) -> type[Goal]:
    """Make ``kind`` known under its keyword ``kind.kind`` (usable as a class decorator)."""
    keyword = kind.kind
    if not keyword or not keyword.isupper() or keyword == Behaviour.kind:
        raise ValueError(f"a goal kind needs an upper-case keyword other than {Behaviour.kind}, got {keyword!r}")
    if GOAL_KINDS.get(keyword, kind) is not kind:
        raise ValueError(f"goal kind {keyword} is already registered")
    GOAL_KINDS[keyword] = kind
    return kind


def unregister(keyword: str) -> None:
    """Forget a kind (tests that register one of their own)."""
    GOAL_KINDS.pop(keyword, None)


def node_from(kind: str, label: str) -> Node:
    """A childless node of the ``kind`` a message names (a leaf from its label): how trees are rebuilt
    from messages. ValueError for a kind or leaf label nobody registered."""
    if kind == Behaviour.kind:
        return Behaviour.from_label(label)
    if kind not in GOAL_KINDS:
        raise ValueError(f"unknown node kind {kind!r} (known: {', '.join([*GOAL_KINDS, Behaviour.kind])})")
    return GOAL_KINDS[kind]([])


@register
class Then(Goal):
    """Children run left to right: child k may start once children 0..k-1 are done."""

    kind = "THEN"
    symbol = "{-}"  # py_trees' sequence
    shape = "box"

    def predecessors(self, child: Node) -> list[Node]:
        return self.children[: self.children.index(child)]

    def allowed_children(self) -> list[Node]:
        if self.state.peer_done:
            return []
        return [c for c in self.children if not c.state.peer_done][:1]

    def potential(self, allowed: list[Node]) -> float:
        return allowed[0].state.activation_potential  # the current child's


@register
class And(Goal):
    """All children must be done, in any order; different robots may run them at once."""

    kind = "AND"
    symbol = "/_/"  # py_trees' parallel
    shape = "parallelogram"

    def allowed_children(self) -> list[Node]:
        if self.state.peer_done:
            return []
        return [c for c in self.children if not c.state.peer_done]

    def share(self, inflow: float, allowed: int) -> float:
        return inflow / allowed

    def potential(self, allowed: list[Node]) -> float:
        return sum(c.state.activation_potential for c in allowed) / len(allowed)  # the mean of the open ones


@register
class Or(Goal):
    """Exactly one child is to be done; once one is taken anywhere on the team, the others close."""

    kind = "OR"
    symbol = "[o]"  # py_trees' selector
    shape = "octagon"
    exclusive = True

    def needed(self) -> int:
        return 1

    def allowed_children(self) -> list[Node]:
        if self.state.peer_done:
            return []
        taken = [c for c in self.children if c.taken]
        return [c for c in taken if not c.state.peer_done][:1] if taken else list(self.children)

    def potential(self, allowed: list[Node]) -> float:
        # The best alternative's; nothing to win here any more once an alternative is taken.
        if any(c.taken for c in self.children):
            return 0.0
        return max(c.state.activation_potential for c in allowed)

    def work(self, child_work: Sequence[float]) -> float:
        for child, work in zip(self.children, child_work, strict=True):
            if child.taken:
                return work  # the branch chosen
        return min(child_work)

    def detours(self, child_work: Sequence[float]) -> list[float]:
        if self.state.peer_done or any(c.taken for c in self.children):
            return []
        cheapest = min(child_work)
        return [work - cheapest for work in child_work]
