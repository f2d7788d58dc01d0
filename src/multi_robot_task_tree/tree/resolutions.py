"""Which sets of leaves would complete a task: its alternatives resolved, one set per way to finish it.

A task with alternatives (an OR, or any kind that needs fewer children than it has) can be finished in
several ways; each way is a set of leaves, a *resolution*. Schedulers plan each resolution as a plain
problem with an order (its leaves and their :meth:`~multi_robot_task_tree.tree.nodes.TaskTree.predecessors`)
and keep the best: the benchmark's exhaustive optimum over all of them from the start, the robots'
planner over what is left of them mid-run, capped so a decision costs a bounded time. Both take them
from here, so the two are judged on the same ways to finish the task.

The walk asks each goal for its :meth:`~multi_robot_task_tree.tree.nodes.Goal.choices` (the sets of
open children that would complete it, given what is done and where work has begun) and each node
whether it is already complete; it never looks at a kind's name, so a kind registered anywhere resolves
by its own rules.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass

from .nodes import Goal, Node


@dataclass(frozen=True)
class Resolutions:
    """The sets of leaf ids still to do that would each complete a node, in rank order.

    Ranked by total ``work`` when one was given (the cheapest first), then by their sorted ids, so the
    order is the same on every robot and in every run. ``truncated``: there were more than the cap, and
    only the cheapest were kept, so a search over them is not exhaustive.
    """

    options: tuple[frozenset[str], ...]
    truncated: bool = False


def resolutions(node: Node, done: Collection[str] = frozenset(), taken: Collection[str] = frozenset(), *,
                cap: int | None = None, work: Mapping[str, float] | None = None) -> Resolutions:
    """The sets of not-yet-done leaves (ids) that would complete ``node``, one child set of each goal's
    :meth:`~multi_robot_task_tree.tree.nodes.Goal.choices` at a time.

    ``done``: leaves finished; ``taken``: leaves started or finished (closes the other children of an
    exclusive goal). A complete node has one resolution, the empty set. ``cap``: keep at most this many,
    the ones of least total ``work`` (each leaf's, e.g. its shortest duration), cut at every goal as the
    sets are combined so their count stays bounded on any tree; None: all of them.
    """
    cut: list[bool] = []
    options = _resolve(node, done, taken, _Ranking(cap, work, cut))
    return Resolutions(tuple(options), truncated=bool(cut))


@dataclass(frozen=True)
class _Ranking:
    """How sets of leaves are ordered and cut while they are combined; ``cut`` records every cut."""

    cap: int | None
    work: Mapping[str, float] | None
    cut: list[bool]

    def best(self, options: Iterable[frozenset[str]]) -> list[frozenset[str]]:
        if self.work is None:
            ranked = sorted(set(options), key=sorted)
        else:
            work = self.work
            ranked = sorted(set(options), key=lambda s: (sum(work[i] for i in s), sorted(s)))
        if self.cap is not None and len(ranked) > self.cap:
            self.cut.append(True)
            return ranked[: self.cap]
        return ranked


def _resolve(node: Node, done: Collection[str], taken: Collection[str], ranking: _Ranking) -> list[frozenset[str]]:
    if node.completed_by(done):
        return [frozenset()]
    if not isinstance(node, Goal):
        return [frozenset([node.id])]
    found: list[frozenset[str]] = []
    for children in node.choices(done, taken):
        options = [frozenset()]
        for child in children:  # combine the children one at a time, ranked and cut at each step
            options = ranking.best(a | b for a in options for b in _resolve(child, done, taken, ranking))
        found += options
    return ranking.best(found)
