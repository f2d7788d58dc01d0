"""The team's decision rules simulated on the duration model of :mod:`bench.schedule` (a diagnostic).

The model is the robots' own (their motion model; every step leaves the gripper at home), so a rule's
simulated makespan is what a team run would take without the protocol's latency.

Each robot, when free, decides from the exact shared state (no messages, no latency): robots free at the
same moment decide one after the other, in team order, each seeing the steps the others just took, as the
claim rule serialises them. Rules:

* :func:`lookahead`: each robot its own :class:`~multi_robot_task_tree.robot.allocation.LookAhead`, as in
  the product (``budget``: search nodes per plan; 0: the list schedule alone);
* :func:`chained`: no plan, a potential: the free robot takes the allowed step with the least travel
  plus OR detour (the branch's extra work, as ``activation.or_detours``) minus ``weight`` times the work
  chained behind the step (its later THEN siblings'); ``weight`` 0 is the paper's rule with OR
  detours, robot by robot (the controller's default before the look-ahead).

``./rosenv python -m bench.simulated_team [--budgets 0,200,1000,4000] [--weights 0,0.5,1,2]`` prints each
rule's makespan over the optimum on the allocation benchmark's instances (no team runs: seconds).
"""

from __future__ import annotations

import copy
from collections.abc import Callable

from multi_robot_task_tree.robot import allocation
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree

from .schedule import Model, Schedule, least_durations, mark

Rule = Callable[["TeamSim", str], Behaviour | None]


class TeamSim:
    """Robots deciding one at a time whenever they are free; steps end on the model's durations.

    The tree (a private copy) holds the team's view in its states, as on a robot.
    """

    def __init__(self, model: Model, tree: TaskTree):
        self.model, self.tree = model, copy.deepcopy(tree)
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
        mark(self.tree, self.done, self.done | set(self.running))
        return [leaf for leaf in self.tree.leaves if not leaf.taken and activation.precondition(leaf)]

    def run(self, rule: Rule) -> Schedule:
        while not self.tree.root.state.peer_done:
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
            mark(self.tree, self.done, self.done | set(self.running))
        return self.schedule

    def _start(self, robot: str, leaf: Behaviour) -> None:
        assert leaf in self.allowed_now(), f"{robot} took {leaf.label}, which is not allowed"
        end = self.t + self.model.duration(robot, self.position[robot], leaf)
        self.schedule.steps.append((robot, leaf.label, self.t, end))
        self.running[leaf.id] = (robot, end)
        self.position[robot] = self.model.end_position(robot, leaf)
        self.free_at[robot] = end


def lookahead(budget: int = allocation.DEFAULT_BUDGET) -> Callable[[Model, TaskTree], Rule]:
    """Each robot its own :class:`~multi_robot_task_tree.robot.allocation.LookAhead`, as in the product, on
    the product's step model (the model's :class:`~multi_robot_task_tree.behaviours.motion.PickAndPlaceSteps`)."""
    def make(model: Model, tree: TaskTree) -> Rule:
        minds = {r: allocation.LookAhead(r, tree, model.steps, model.robots, budget=budget) for r in model.robots}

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
    sim = TeamSim(model, tree)
    return sim.run(make_rule(model, sim.tree))


def chained(weight: float) -> Callable[[Model, TaskTree], Rule]:
    """The potential that weighs the work chained behind a step against the distance to it."""
    def make(model: Model, tree: TaskTree) -> Rule:
        least = least_durations(model, tree)

        def work(node: Node) -> float:  # the least work left under a node, each goal as its kind says
            if node.state.peer_done:
                return 0.0
            if node.is_leaf:
                return least[node.id]
            return node.work([work(c) for c in node.children])

        def cost(sim: TeamSim, me: str, leaf: Behaviour, detours: dict[str, float]) -> float:
            chain = 0.0
            child: Node = leaf
            for parent in leaf.ancestors():  # the work that must wait for this step: later THEN siblings'
                chain += sum(work(s) for s in parent.children if child in parent.predecessors(s))
                child = parent
            return model.bid(sim.position[me], leaf.obj) / model.speed + detours.get(leaf.id, 0.0) - weight * chain

        def rule(sim: TeamSim, me: str | None) -> Behaviour | None:
            if me is None:
                return None
            options = sim.allowed_now()  # marks the tree with the team's view
            detours = activation.or_detours(sim.tree, lambda x: least[x.id])
            return min(options, key=lambda leaf: (cost(sim, me, leaf, detours), leaf.index)) if options else None
        return rule
    return make


def main(argv: list[str] | None = None) -> int:
    """Each rule's makespan over the optimum on the allocation benchmark's two sets, without team runs."""
    import argparse
    import sys
    import time

    from multi_robot_task_tree.tree.loader import parse_task

    from .cases import random_instance
    from .common import mean, table, write_result
    from .schedule import greedy, optimum

    parser = argparse.ArgumentParser(prog="bench.simulated_team", description=main.__doc__)
    parser.add_argument("--instances", type=int, default=24, help="small set: seeds from 1000, 2 or 3 robots, 8 leaves")
    parser.add_argument("--large-instances", type=int, default=150, help="large set: seeds from 2000, 2-4 robots, 12 leaves")
    parser.add_argument("--budgets", default="0,200,1000,4000", help="look-ahead search budgets (nodes per plan)")
    parser.add_argument("--weights", default="0,0.5,1,2", help="weights of the chained-work potential")
    parser.add_argument("--out-dir", default=None)
    args = parser.parse_args(argv)
    rules = {f"lookahead, budget {b}": lookahead(int(b)) for b in args.budgets.split(",") if b}
    rules |= {f"chained work x{w}": chained(float(w)) for w in args.weights.split(",") if w}
    sets = {"small": [random_instance(1000 + i, 2 + i % 2, 8) for i in range(args.instances)],
            "large": [random_instance(2000 + i, 2 + i % 3, 12) for i in range(args.large_instances)]}
    results, rows = {}, []
    for name, cases in sets.items():
        ratios: dict[str, list[float]] = {rule: [] for rule in rules}
        cpu: dict[str, float] = dict.fromkeys(rules, 0.0)
        for case in cases:
            tree, model = parse_task(case["task"]), Model.of_case(case)
            best = optimum(model, tree, greedy(model, tree, or_aware=True))[0].makespan
            for rule, make in rules.items():
                started = time.process_time()
                ratios[rule].append(simulate(model, tree, make).makespan / best)
                cpu[rule] += time.process_time() - started
        results[name] = {rule: {"mean_ratio": mean(r), "worst_ratio": max(r), "cpu_s": cpu[rule], "ratios": r}
                         for rule, r in ratios.items()}
        rows += [[name, rule, f"{mean(r):.3f}", f"{max(r):.3f}", cpu[rule]] for rule, r in ratios.items()]
    headers = ["set", "rule", "mean ratio", "worst ratio", "CPU s (all decisions)"]
    print(table(headers, rows))
    path = write_result("simulated_team", vars(args), results, args.out_dir, argv=argv,
                        extra={"table_md": table(headers, rows, markdown=True)})
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
