"""The team's decision rules simulated on the duration model of :mod:`bench.schedule` (a diagnostic).

Each robot, when free, decides from the exact shared state (no messages, no latency): robots free at the
same moment decide one after the other, in team order, each seeing the steps the others just took, as the
claim rule serialises them. Rules:

* :func:`lookahead`: each robot its own :class:`~multi_robot_task_tree.robot.allocation.LookAhead`, as in
  the product (``budget``: search nodes per plan; 0: the list schedule alone);
* :func:`chained`: no plan, a potential: the free robot takes the allowed step with the least travel
  plus OR detour (the branch's extra work, as ``activation.or_detours``) minus ``weight`` times the work
  chained behind the step (its later THEN siblings'); ``weight`` 0 is the paper's rule with OR
  detours, robot by robot (the controller's default before the look-ahead).
"""

from __future__ import annotations

from collections.abc import Callable

from multi_robot_task_tree.robot import allocation
from multi_robot_task_tree.tree.nodes import Behaviour, Node, NodeKind, TaskTree

from .schedule import Model, Schedule, _taken_under, allowed, least_durations, node_done

Rule = Callable[["TeamSim", str], Behaviour | None]


class ModelSteps:
    """:class:`bench.schedule.Model` as an allocation step model."""

    def __init__(self, model: Model):
        self.model = model

    def duration(self, robot, position, leaf):
        return self.model.duration(position, leaf.obj)

    def end_position(self, robot, leaf):
        return self.model.places[leaf.obj]


class TeamSim:
    """Robots deciding one at a time whenever they are free; steps end on the model's durations."""

    def __init__(self, model: Model, tree: TaskTree):
        self.model, self.tree = model, tree
        self.steps = ModelSteps(model)
        self.t = 0.0
        self.position = dict(model.robots)
        self.free_at = dict.fromkeys(model.robots, 0.0)
        self.done: set[str] = set()
        self.done_order: list[str] = []
        self.done_by: dict[str, str] = {}
        self.running: dict[str, tuple[str, float]] = {}
        self.schedule = Schedule()
        self.plans = 0

    def allowed_now(self) -> list[Behaviour]:
        taken = self.done | set(self.running)
        return [leaf for leaf in self.tree.leaves if allowed(leaf, self.done, taken)]

    def run(self, rule: Rule) -> Schedule:
        while not node_done(self.tree.root, self.done):
            for robot in self.model.robots:
                if self.free_at[robot] <= self.t + 1e-9:
                    leaf = rule(self, robot)
                    if leaf is not None:
                        self._start(robot, leaf)
                        rule(self, None)  # everyone hears of the claim at once
            if not self.running:
                raise RuntimeError(f"stuck at t={self.t}: nothing runs and nobody starts")
            self.t = min(end for _, end in self.running.values())
            for leaf_id, (_, end) in list(self.running.items()):
                if end <= self.t + 1e-9:
                    robot, _ = self.running.pop(leaf_id)
                    self.done.add(leaf_id)
                    self.done_order.append(leaf_id)
                    self.done_by[leaf_id] = robot
        return self.schedule

    def _start(self, robot: str, leaf: Behaviour) -> None:
        assert leaf in self.allowed_now(), f"{robot} took {leaf.label}, which is not allowed"
        end = self.t + self.model.duration(self.position[robot], leaf.obj)
        self.schedule.steps.append((robot, leaf.label, self.t, end))
        self.running[leaf.id] = (robot, end)
        self.position[robot] = self.model.places[leaf.obj]
        self.free_at[robot] = end


def lookahead(budget: int = allocation.DEFAULT_BUDGET) -> Callable[[Model, TaskTree], Rule]:
    """Each robot its own :class:`~multi_robot_task_tree.robot.allocation.LookAhead`, as in the product."""
    def make(model: Model, tree: TaskTree) -> Rule:
        steps = ModelSteps(model)
        minds = {r: allocation.LookAhead(r, tree, steps, model.robots, budget=budget) for r in model.robots}

        def rule(sim: TeamSim, me: str | None) -> Behaviour | None:
            held = {leaf_id: robot for leaf_id, (robot, _) in sim.running.items()}
            done = {leaf_id: sim.done_by[leaf_id] for leaf_id in sim.done_order}
            for mind in minds.values():
                mind.observe(sim.t, done, held)
            if me is None:
                return None
            allowed_now = sim.allowed_now()
            view = allocation.View(sim.t, sim.t, sim.position[me], tuple(r for r in model.robots if r != me), done, held,
                                   tuple(allowed_now), frozenset(leaf.id for leaf in sim.tree.leaves
                                                                 if leaf.id not in sim.done and leaf.id not in held))
            choice = minds[me].choose(view)
            sim.plans = sum(m.plans for m in minds.values())
            return None if choice is None else choice.leaf
        return rule
    return make


def simulate(model: Model, tree: TaskTree, make_rule: Callable[[Model, TaskTree], Rule]) -> Schedule:
    return TeamSim(model, tree).run(make_rule(model, tree))


def chained(weight: float) -> Callable[[Model, TaskTree], Rule]:
    """The potential that weighs the work chained behind a step against the distance to it."""
    def make(model: Model, tree: TaskTree) -> Rule:
        least = least_durations(model, tree)

        def work(node: Node, done: set[str]) -> float:
            if node_done(node, done):
                return 0.0
            if node.is_leaf:
                return least[node.id]
            parts = [work(c, done) for c in node.children]
            return min(parts) if node.kind is NodeKind.OR else sum(parts)

        def cost(sim: TeamSim, me: str, leaf: Behaviour) -> float:
            travel = model.bid(sim.position[me], leaf.obj) / model.speed
            taken = sim.done | set(sim.running)
            detour = chain = 0.0
            child: Node = leaf
            for parent in leaf.ancestors():
                if parent.kind is NodeKind.OR and not any(_taken_under(c, taken) for c in parent.children):
                    detour += work(child, sim.done) - min(work(c, sim.done) for c in parent.children)
                elif parent.kind is NodeKind.THEN:
                    chain += sum(work(s, sim.done) for s in parent.children[parent.children.index(child) + 1:])
                child = parent
            return travel + detour - weight * chain

        def rule(sim: TeamSim, me: str | None) -> Behaviour | None:
            if me is None:
                return None
            options = sim.allowed_now()
            return min(options, key=lambda leaf: (cost(sim, me, leaf), leaf.index)) if options else None
        return rule
    return make
