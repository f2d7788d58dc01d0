"""Allocation baselines on the robots' own duration model: the optimum, an auction, a greedy planner.

The model is the one the kinematic robots run and plan with: a step is a PickAndPlace timed by
:class:`~multi_robot_task_tree.behaviours.motion.MotionModel` (approach, grasp, lift, carry, place,
retreat; calibrated for the sim's pr2 and baxter, straight lines at ``speed`` m/s with ``grasp_s`` to
grasp and again to release for every other robot, such as the benchmarks' r0, r1, ...), taken from
wherever the gripper is, and it leaves the gripper at the robot's home (its ``gripper_start``), as
:class:`~multi_robot_task_tree.behaviours.motion.PickAndPlaceSteps` says: the very step model the
robots' look-ahead plans with. A step may start when the leaves before it under every THEN above it are
done; an OR needs one child, and once a leaf under one child is started the other children are closed.

Planners (all with zero decision latency, so they bound what a perfect protocol could do):

* :func:`optimum`: exhaustive branch and bound over which OR children to do, which robot does each step
  and in which order. Schedules are enumerated in order of start time, each exactly once (a schedule
  where every step starts as soon as its robot and its predecessors allow is fixed by its assignment
  and orders, and dispatching its steps by (start, robot, step) rebuilds it), pruned by a critical-path
  and a workload bound.
* :func:`auction`: a sequential single-item auction: each step, in the order steps become allowed,
  goes to the free robot with the lowest distance bid (alternatives of an OR are bid on together).
* :func:`greedy`: a central planner that, whenever robots are free, repeatedly gives the globally
  nearest (free robot, allowed step) pair.
* :func:`replay`: the makespan of a given assignment and order (e.g. what our robots did), with every
  step started as early as possible: the allocation's quality without the protocol's latency.

**Why the optimum has a branch and bound of its own.** The robots' planner
(:func:`multi_robot_task_tree.robot.allocation.plan`) is a branch and bound too, and this one is kept
apart from it on purpose: the optimum is the judge of that planner. ``test/test_allocation.py`` checks
that the planner, unbounded, finds the optimum's makespan, and ``bench/allocation`` reports the robots'
makespans as ratios to it. Were the optimum the planner's own search, a flaw in it (a bound that prunes
the best schedule, a dispatch rule that skips one) would raise both figures alike: the check would
compare the code with itself and pass, and the ratios would look better for the flaw. Written apart, and
itself checked against plain brute force on small trees (``test/test_bench_smoke.py``), it shows such a
flaw as a difference. It also searches what the planner may not: every resolution (the planner keeps
the 32 of least work) with no node budget. What both share are the tree's walks (which sets of leaves
complete the task, ``tree/resolutions.py``; their order, ``TaskTree.predecessors``): the task's meaning,
not the search being judged, and tested on their own (``test/test_tree_walks.py``); the brute force
takes what may start from the activation rules rather than from the resolutions, so it checks them too.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from multi_robot_task_tree.behaviours.motion import (
    DEFAULT_GRASP_S,
    DEFAULT_ROBOT_SPEED,
    MotionModel,
    PickAndPlaceSteps,
)
from multi_robot_task_tree.geometry import Point
from multi_robot_task_tree.robot.claims import conflict_sets
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.nodes import Behaviour, TaskTree
from multi_robot_task_tree.tree.resolutions import resolutions


@dataclass
class Model:
    """Where everything is, and the robots' step model: how long a robot's step takes from a given gripper
    position, and where it leaves the gripper.

    ``motion``: the robots' motion model; by default the shipped calibration with ``speed`` and ``grasp_s``
    for the robots it does not cover, as ``MotionModel.load`` gives the kinematic robots. ``bases``: each
    robot's base (the calibrated robots' pause beside the place depends on it); a robot without one has
    its gripper start for base, as in ``KinematicWorld.for_points``.
    """

    robots: dict[str, Point]  # gripper start, which is also home, in team order
    objects: dict[str, Point]
    places: dict[str, Point]
    bases: dict[str, Point] = field(default_factory=dict)
    speed: float = DEFAULT_ROBOT_SPEED
    grasp_s: float = DEFAULT_GRASP_S
    motion: MotionModel | None = None

    def __post_init__(self) -> None:
        if self.motion is None:
            self.motion = MotionModel.load(robot_speed=self.speed, grasp_s=self.grasp_s)
        self.bases = {name: tuple(self.bases.get(name, start)) for name, start in self.robots.items()}
        self.steps = PickAndPlaceSteps(self.motion, {name: (self.bases[name], start)
                                                     for name, start in self.robots.items()},
                                       self.objects, self.places)

    @classmethod
    def of_case(cls, case: dict, speed: float = DEFAULT_ROBOT_SPEED, grasp_s: float = DEFAULT_GRASP_S) -> Model:
        """A case's model; every robot needs its ``base``, as the scenario ``run_kinematic`` writes for it."""
        missing = [name for name, r in case["robots"].items() if "base" not in r]
        if missing:
            raise ValueError(f"case {case.get('name', '?')}: robots {', '.join(missing)} have no base")
        return cls({name: tuple(r["gripper_start"]) for name, r in case["robots"].items()},
                   {name: tuple(o["position"]) for name, o in case["objects"].items()},
                   {name: tuple(o["place"]) for name, o in case["objects"].items()},
                   {name: tuple(r["base"]) for name, r in case["robots"].items()}, speed, grasp_s)

    def duration(self, robot: str, gripper: Point, leaf: Behaviour) -> float:
        """How long ``robot`` takes for ``leaf`` with its gripper at ``gripper`` (the robots' PickAndPlace)."""
        return self.steps.duration(robot, gripper, leaf)

    def end_position(self, robot: str, leaf: Behaviour) -> Point:
        """Where ``leaf`` leaves ``robot``'s gripper: home."""
        return self.steps.end_position(robot, leaf)

    def bid(self, gripper: Point, obj: str) -> float:
        """A robot's distance bid: how far its gripper is from the object."""
        return math.dist(gripper, self.objects[obj])


@dataclass
class Schedule:
    """Who did what, when: (robot, leaf label, start, end), and the makespan."""

    steps: list[tuple[str, str, float, float]] = field(default_factory=list)

    @property
    def makespan(self) -> float:
        return max((s[3] for s in self.steps), default=0.0)

    def allocation(self) -> list[str]:
        return sorted(f"{robot}:{label}" for robot, label, _, _ in self.steps)


# --- the team's view of the tree ------------------------------------------------------------------
def mark(tree: TaskTree, done: set[str], taken: set[str]) -> None:
    """Write the team's view into the tree's states: leaves ``taken`` (ids, started) and ``done`` (ids,
    finished; a subset of taken), and the goals' flags derived from them (as every robot does)."""
    for leaf in tree.leaves:
        leaf.state.peer_done = leaf.id in done
        leaf.state.peer_active = leaf.id in taken and leaf.id not in done
    activation.refresh_goals(tree)


def allowed(tree: TaskTree, leaf: Behaviour, done: set[str], taken: set[str]) -> bool:
    """May ``leaf`` of ``tree`` start now: not started, and every goal above it allows it (THEN
    predecessors done, no other OR branch started). Writes the team's view into the tree (:func:`mark`)."""
    if leaf.id in taken:
        return False
    mark(tree, done, taken)
    return activation.precondition(leaf)


# --- event simulation (auction, greedy) ----------------------------------------------------------------
Policy = Callable[["_Sim", list[Behaviour], list[str]], tuple[str, Behaviour] | None]


class _Sim:
    """A run on the duration model; the tree (a private copy) holds the team's view, as on a robot."""

    def __init__(self, model: Model, tree: TaskTree):
        self.model = model
        self.tree = copy.deepcopy(tree)
        self.t = 0.0
        self.position = dict(model.robots)
        self.free_at = {name: 0.0 for name in model.robots}
        self.done: set[str] = set()
        self.taken: set[str] = set()
        self.running: list[tuple[float, str, Behaviour]] = []
        self.allowed_since: dict[str, float] = {}
        self.schedule = Schedule()
        self.conflicts = conflict_sets(self.tree)
        mark(self.tree, self.done, self.taken)

    def run(self, policy: Policy) -> Schedule:
        while not self.tree.root.state.peer_done:
            while True:
                allowed_now = [leaf for leaf in self.tree.leaves if not leaf.taken and activation.precondition(leaf)]
                for leaf in allowed_now:
                    self.allowed_since.setdefault(leaf.id, self.t)
                free = [r for r in self.model.robots if self.free_at[r] <= self.t]
                if not allowed_now or not free:
                    break
                choice = policy(self, allowed_now, free)
                if choice is None:
                    break
                self._start(*choice)
            if not self.running:
                raise RuntimeError("the simulation is stuck: nothing runs and nothing can start")
            self.t = min(end for end, _, _ in self.running)
            for item in [r for r in self.running if r[0] <= self.t]:
                self.running.remove(item)
                self.done.add(item[2].id)
            mark(self.tree, self.done, self.taken)
        return self.schedule

    def _start(self, robot: str, leaf: Behaviour) -> None:
        end = self.t + self.model.duration(robot, self.position[robot], leaf)
        self.schedule.steps.append((robot, leaf.label, self.t, end))
        self.taken.add(leaf.id)
        self.position[robot] = self.model.end_position(robot, leaf)
        self.free_at[robot] = end
        self.running.append((end, robot, leaf))
        mark(self.tree, self.done, self.taken)


def auction(model: Model, tree: TaskTree) -> Schedule:
    """Sequential single-item auction, lowest distance bid among the free robots wins."""
    def policy(sim: _Sim, allowed_now: list[Behaviour], free: list[str]):
        item = min(allowed_now, key=lambda leaf: (sim.allowed_since[leaf.id], leaf.index))
        group = [leaf for leaf in allowed_now if leaf is item or leaf.id in sim.conflicts[item.id]]
        return min(((r, leaf) for leaf in group for r in free),
                   key=lambda p: (model.bid(sim.position[p[0]], p[1].obj), p[1].index))

    return _Sim(model, tree).run(policy)


def greedy(model: Model, tree: TaskTree, *, or_aware: bool = False, eta_aware: bool = False) -> Schedule:
    """Central planner: the globally nearest (free robot, allowed step) pair first.

    Two variants test proposals for our decision rule:

    * ``or_aware``: a step under an open OR is charged, on top of its distance, the extra work of its
      branch over the cheapest branch of that OR (the sum of its other open steps' least durations, in
      metres at the robot speed), so an OR is not decided by whichever branch's first step is nearest;
    * ``eta_aware``: a free robot does not take a step that a busy robot would reach sooner (its
      current step's end plus its travel from that step's place); it waits or takes another.
    """
    least = least_durations(model, tree)

    def policy(sim: _Sim, allowed_now: list[Behaviour], free: list[str]):
        # or_aware: the controller's own rule, on the least work of each step (metres at the robot speed).
        detours = activation.or_detours(sim.tree, lambda x: least[x.id] * model.speed) if or_aware else {}
        pairs = [(r, leaf) for leaf in allowed_now for r in free]
        if eta_aware:
            busy = [b for b in model.robots if sim.free_at[b] > sim.t]

            def sooner_elsewhere(r: str, leaf: Behaviour) -> bool:
                mine = sim.t + model.bid(sim.position[r], leaf.obj) / model.speed
                return any(sim.free_at[b] + model.bid(sim.position[b], leaf.obj) / model.speed < mine for b in busy)

            pairs = [p for p in pairs if not sooner_elsewhere(*p)]
        if not pairs:
            return None
        return min(pairs, key=lambda p: (model.bid(sim.position[p[0]], p[1].obj) + detours.get(p[1].id, 0.0),
                                         p[1].index))

    return _Sim(model, tree).run(policy)


def least_durations(model: Model, tree: TaskTree) -> dict[str, float]:
    """Each leaf's shortest possible duration: by any robot, from any position its gripper could be in
    when it starts the leaf (its start, or where another leaf leaves it)."""
    return {leaf.id: min(model.duration(r, p, leaf) for r in model.robots
                         for p in _positions_before(model, r, leaf, tree.leaves))
            for leaf in tree.leaves}


def _positions_before(model: Model, robot: str, leaf: Behaviour, leaves: list[Behaviour]) -> set[Point]:
    """Where ``robot``'s gripper may be as it starts ``leaf``: its start, or where one of the other
    ``leaves`` leaves it."""
    return {model.robots[robot]} | {model.end_position(robot, other) for other in leaves if other.id != leaf.id}


# --- the optimum ---------------------------------------------------------------------------------------
class _BranchAndBound:
    """Optimal makespan for one resolution (a fixed set of leaves with THEN precedence).

    Independent of the robots' planner by design (the module's docstring says why): do not fold the two.
    """

    EPS = 1e-9

    def __init__(self, model: Model, tree: TaskTree, leaves: frozenset[str], upper: float):
        self.robots = list(model.robots)
        self.ids = sorted(leaves, key=lambda i: tree.by_id[i].index)
        n, k = len(self.ids), len(self.robots)
        index = {leaf_id: i for i, leaf_id in enumerate(self.ids)}
        chosen = [tree.by_id[i] for i in self.ids]
        preds = tree.predecessors(leaves)
        self.pred_mask = [sum(1 << index[p] for p in preds[i]) for i in self.ids]
        self.preds = [[index[p] for p in preds[i]] for i in self.ids]
        # Gripper positions, numbered: the robots' starts 0..k-1, then where a step leaves a robot (home).
        positions: dict[Point, int] = {}
        for r in self.robots:
            positions.setdefault(model.robots[r], len(positions))
        self.start_pos = [positions[model.robots[r]] for r in self.robots]
        self.end_pos = [[positions.setdefault(model.end_position(r, leaf), len(positions)) for leaf in chosen]
                        for r in self.robots]
        # dur[r][p][u]: robot r's duration of step u from position p (None where r's gripper never is).
        reach = [{self.start_pos[r], *self.end_pos[r]} for r in range(k)]
        points = list(positions)
        self.dur = [[[model.duration(self.robots[r], points[p], leaf) for leaf in chosen] if p in reach[r] else None
                     for p in range(len(points))] for r in range(k)]
        # The least duration of u: any robot, from its start or from where another chosen step leaves it.
        self.min_dur = [min(self.dur[r][p][u] for r in range(k)
                            for p in {self.start_pos[r]} | {self.end_pos[r][v] for v in range(n) if v != u})
                        for u in range(n)]
        succs = [[v for v in range(n) if u in self.preds[v]] for u in range(n)]
        self.tail = [0.0] * n  # the longest chain of minimal durations that must follow u
        for u in reversed(range(n)):  # successors come later in pre-order
            self.tail[u] = max((self.min_dur[v] + self.tail[v] for v in succs[u]), default=0.0)
        self.n, self.k = n, k
        self.full = (1 << n) - 1
        self.best = upper
        self.best_plan: list[tuple[int, int, float, float]] | None = None
        self.nodes = 0

    def solve(self) -> float:
        self._dfs(0, list(self.start_pos), [0.0] * self.k, [0.0] * self.n, (-1.0, -1, -1), 0.0, [])
        return self.best

    def _bound(self, mask: int, free: list[float], ends: list[float], last_start: float, span: float) -> float:
        bound = span
        work = sum(max(f, last_start) for f in free)
        est = [0.0] * self.n
        earliest_free = max(min(free), last_start)
        for u in range(self.n):  # ids are in pre-order, predecessors come first
            if mask >> u & 1:
                continue
            e = earliest_free
            for p in self.preds[u]:
                e = max(e, ends[p] if mask >> p & 1 else est[p] + self.min_dur[p])
            est[u] = e
            bound = max(bound, e + self.min_dur[u] + self.tail[u])
            work += self.min_dur[u]
        return max(bound, work / self.k)

    def _dfs(self, mask: int, pos: list[int], free: list[float], ends: list[float], last: tuple[float, int, int],
             span: float, plan: list) -> None:
        self.nodes += 1
        if mask == self.full:
            if span < self.best - self.EPS:
                self.best, self.best_plan = span, list(plan)
            return
        if self._bound(mask, free, ends, last[0], span) >= self.best - self.EPS:
            return
        options = []
        for u in range(self.n):
            if mask >> u & 1 or (self.pred_mask[u] & mask) != self.pred_mask[u]:
                continue
            ready = max((ends[p] for p in self.preds[u]), default=0.0)
            for r in range(self.k):
                start = max(free[r], ready)
                key = (start, r, u)
                if start < last[0] - self.EPS or (abs(start - last[0]) <= self.EPS and (r, u) <= last[1:]):
                    continue
                options.append((start + self.dur[r][pos[r]][u], key))
        options.sort()
        for end, (start, r, u) in options:
            if max(span, end) >= self.best - self.EPS:
                continue
            old_pos, old_free, old_end = pos[r], free[r], ends[u]
            pos[r], free[r], ends[u] = self.end_pos[r][u], end, end
            plan.append((r, u, start, end))
            self._dfs(mask | 1 << u, pos, free, ends, (start, r, u), max(span, end), plan)
            plan.pop()
            pos[r], free[r], ends[u] = old_pos, old_free, old_end

    def schedule(self, tree: TaskTree) -> Schedule:
        return Schedule([(self.robots[r], tree.by_id[self.ids[u]].label, s, e) for r, u, s, e in self.best_plan or []])


def optimum(model: Model, tree: TaskTree, incumbent: Schedule | None = None) -> tuple[Schedule, dict]:
    """The best schedule over all OR choices, assignments and orders.

    ``incumbent``: a feasible schedule already known (e.g. the greedy one); it bounds the search from the
    start and is returned when nothing beats it.
    """
    best = incumbent
    best_span = incumbent.makespan if incumbent is not None else math.inf
    searched = 0
    options = resolutions(tree.root).options
    for leaves in options:
        solver = _BranchAndBound(model, tree, leaves, best_span)
        span = solver.solve()
        searched += solver.nodes
        if solver.best_plan is not None and span < best_span:
            best_span, best = span, solver.schedule(tree)
    if best is None:
        raise ValueError("the tree has no complete schedule")
    return best, {"search_nodes": searched, "resolutions": len(options)}


def replay(model: Model, tree: TaskTree, executions: list[dict]) -> Schedule:
    """Each robot's steps in the order it ran them, every step as early as robot and predecessors allow."""
    done_leaves = frozenset(tree.by_label[e["behavior"]].id for e in executions
                            if e.get("end") is not None and e.get("outcome", "done") == "done")
    preds = tree.predecessors(done_leaves)
    queues = {robot: [tree.by_label[e["behavior"]] for e in sorted(executions, key=lambda e: e["start"])
                      if e["robot"] == robot and tree.by_label[e["behavior"]].id in done_leaves]
              for robot in model.robots}
    position, free = dict(model.robots), {robot: 0.0 for robot in model.robots}
    ends: dict[str, float] = {}
    schedule = Schedule()
    while any(queues.values()):
        progressed = False
        for robot, queue in queues.items():
            while queue and all(p in ends for p in preds[queue[0].id]):
                leaf = queue.pop(0)
                start = max([free[robot]] + [ends[p] for p in preds[leaf.id]])
                end = start + model.duration(robot, position[robot], leaf)
                schedule.steps.append((robot, leaf.label, start, end))
                position[robot], free[robot], ends[leaf.id] = model.end_position(robot, leaf), end, end
                progressed = True
        if not progressed:
            raise ValueError("the executions' orders contradict the tree's THEN order")
    return schedule
