"""Which step a free robot takes: the paper's nearest-first rule, or a look-ahead over the team's plan.

The paper's robots take, among the leaves over the activation threshold, the one with the highest
potential (1 / distance to its object): a robot near a short branch takes it while the long chain behind
another step waits, and a robot that will be free in a second never gets the step it is best placed for.

The look-ahead rule keeps the paper's distribution (no planner process, no leader) and its claim rule,
and changes only the choice. Every robot plans the *whole team's* remaining work from the state the team
shares (what is done, who holds what, where each robot is or will be when its current step ends) with the
same deterministic planner, and claims the first step the plan gives *itself*, if that step may start now.
Because the inputs are the shared state, every robot computes (nearly always) the same plan, so the
robots' claims are each other's parts of one schedule; when their views differ (a message still on its
way), the claim rule settles the conflict as it always does, by the claims' priorities, and the robots
plan again.

The planner (:func:`plan`) is a list schedule refined by a bounded branch and bound:

* the *list schedule* dispatches steps in order of start time, each to the robot that would finish it
  first, the longest chain of work behind a step first: a robot about to be free may get the next step
  of a chain (its teammates then leave it), and OR alternatives are weighed by their whole work;
* the *branch and bound* searches assignments and orders (each robot's sequence, steps started as early
  as robot and THEN order allow) from that schedule down, for at most ``budget`` search nodes, so a
  decision costs a bounded time whatever the tree; on the benchmark's trees (up to 12 leaves) it is
  usually exhaustive, so the plan is optimal for the model.

Which sets of leaves would finish the task (one search each) and in what order their steps must run
are the tree's walks (:mod:`~multi_robot_task_tree.tree.resolutions`, ``TaskTree.predecessors``). The
benchmark's optimum, which judges this planner, has a search of its own (``bench/schedule.py`` says why).

The duration model is the robot's, not the planner's: a :class:`StepModel` says how long a robot takes
for a step from where it is and where it is afterwards (the kinematic robots and the robot nodes give
their motion model's, ``behaviours/motion.PickAndPlaceSteps``; :class:`KinematicSteps` is the plain
straight-line model a robot built without one plans with). Everything here is plain Python: no ROS, no
sockets, no clock but the ``now`` it is given.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Protocol

from ..geometry import Point
from ..tree import activation
from ..tree.nodes import Behaviour, Goal, Node, TaskTree
from ..tree.resolutions import resolutions

MODES = ("paper", "lookahead")
DEFAULT_BUDGET = 1000  # search nodes per plan: about 10 ms here at most; exhaustive on most trees of 12 leaves
MAX_RESOLUTIONS = 32  # OR choices planned separately; beyond this the cheapest ones (by least work)
STALL_S = 1.0  # wall seconds a robot waits for a teammate to take the step the plan gives it now
MAX_OPEN_LEAVES = 16  # a plan over more open steps costs too much per decision: the paper's rule until then
EPS = 1e-9
FIRST = (-math.inf, -1, -1)  # (start, robot, leaf) before every step: where dispatch order begins


class StepModel(Protocol):
    """How long ``robot`` takes for ``leaf`` from ``position``, and where it is afterwards."""

    def duration(self, robot: str, position: Point, leaf: Behaviour) -> float: ...

    def end_position(self, robot: str, leaf: Behaviour) -> Point: ...


@dataclass(frozen=True)
class KinematicSteps:
    """Straight lines at ``speed`` m/s, ``grasp_s`` at each end, and the gripper stays at the place: the step
    model of a robot built without one (``apps/assembly.make_allocator``'s default). Not the kinematic
    robots' motion, which parks the gripper at home after every step (``PickAndPlaceSteps``)."""

    objects: Mapping[str, Point]
    places: Mapping[str, Point]
    speed: float = 0.1
    grasp_s: float = 0.5

    def duration(self, robot: str, position: Point, leaf: Behaviour) -> float:
        obj = self.objects[leaf.obj]
        return (math.dist(position, obj) + math.dist(obj, self.places[leaf.obj])) / self.speed + 2 * self.grasp_s

    def end_position(self, robot: str, leaf: Behaviour) -> Point:
        return self.places[leaf.obj]


@dataclass(frozen=True)
class RobotAt:
    """Where a robot is, or will be when its current step ends, and when that is (team clock)."""

    name: str
    position: Point
    free_at: float


@dataclass(frozen=True)
class Step:
    robot: str
    leaf: str  # leaf id
    start: float
    end: float


@dataclass(frozen=True)
class Plan:
    """The team's remaining work, as this robot's planner sees it; ``exact``: the search was exhaustive."""

    steps: tuple[Step, ...]
    makespan: float
    exact: bool
    search_nodes: int

    def first_step_of(self, robot: str) -> Step | None:
        return min((s for s in self.steps if s.robot == robot), key=lambda s: (s.start, s.leaf), default=None)


def open_steps(node: Node, done: frozenset[str], taken: frozenset[str]) -> int:
    """How many steps are left to start under ``node``, at most (an open OR counts its largest child)."""
    if node.completed_by(done):
        return 0
    if not isinstance(node, Goal):
        return 0 if node.id in taken else 1
    return max((sum(open_steps(c, done, taken) for c in children) for children in node.choices(done, taken)),
               default=0)


# --- the planner ------------------------------------------------------------------------------------------
class _Durations:
    """Each robot's step durations from each gripper position it can be at, for one plan.

    Computed once per (robot, position) over every leaf the plan's resolutions share, so the searches of
    the resolutions (one per OR choice) only index into rows: a robot whose steps all end at one place
    (PickAndPlace parks the arm at home) has two rows, from where it is and from home, not one per leaf.
    ``inf`` where the robot cannot do the leaf.
    """

    def __init__(self, tree: TaskTree, robots: list[RobotAt], model: StepModel,
                 can_do: Callable[[str, Behaviour], bool]):
        self.tree, self.robots, self.model = tree, robots, model
        self._can_do = can_do
        self._rows: dict[tuple[int, Point], dict[str, float]] = {}
        self._ends: dict[tuple[int, str], Point] = {}

    def end_of(self, r: int, leaf_id: str) -> Point:
        key = (r, leaf_id)
        end = self._ends.get(key)
        if end is None:
            end = self._ends[key] = tuple(self.model.end_position(self.robots[r].name, self.tree.by_id[leaf_id]))
        return end

    def row(self, r: int, position: Point, leaves: list[str]) -> list[float]:
        """Robot ``r``'s duration for each of ``leaves`` from ``position``."""
        known = self._rows.setdefault((r, tuple(position)), {})
        out = []
        for leaf_id in leaves:
            value = known.get(leaf_id)
            if value is None:
                name, leaf = self.robots[r].name, self.tree.by_id[leaf_id]
                value = known[leaf_id] = (self.model.duration(name, position, leaf) if self._can_do(name, leaf)
                                          else math.inf)
            out.append(value)
        return out


class _Search:
    """One resolution's scheduling problem: open leaves with THEN precedence, robots with free times.

    Leaves are numbered 0..n-1 in pre-order; running leaves are not scheduled but end at known times
    (``fixed_end``) and hold back their successors. ``pos[r]``: -1 for the robot's current position,
    else the leaf it did last (its end position).
    """

    def __init__(self, tree: TaskTree, leaves: list[str], running: Mapping[str, float], robots: list[RobotAt],
                 durations: _Durations, preds: Mapping[str, frozenset[str]]):
        self.tree, self.ids, self.robots = tree, leaves, robots
        n, k = len(leaves), len(robots)
        self.n, self.k = n, k
        index = {leaf_id: u for u, leaf_id in enumerate(leaves)}
        inf = math.inf
        # dur[r][p + 1][u]: robot r doing leaf u after leaf p (p = -1: from where it is now).
        self.dur = []
        for r, robot in enumerate(robots):
            row_at: dict[Point, list[float]] = {}
            for position in [tuple(robot.position)] + [durations.end_of(r, prev) for prev in leaves]:
                if position not in row_at:
                    row_at[position] = durations.row(r, position, leaves)
            rows = [row_at[tuple(robot.position)]]
            for p, prev in enumerate(leaves):
                after = list(row_at[durations.end_of(r, prev)])
                after[p] = inf  # a leaf is not done twice in a row
                rows.append(after)
            self.dur.append(rows)
        every_row = [row for rows in self.dur for row in rows]
        self.min_dur = [min(column) for column in zip(*every_row, strict=True)] if n else []
        self.preds = [[index[p] for p in preds[i] if p in index] for i in leaves]
        self.pred_mask = [sum(1 << p for p in ps) for ps in self.preds]
        self.release = [max([0.0] + [running[p] for p in preds[i] if p in running]) for i in leaves]
        succs = [[v for v in range(n) if u in self.preds[v]] for u in range(n)]
        self.tail = [0.0] * n  # the least work chained behind u (its THEN successors, in sequence)
        for u in reversed(range(n)):  # successors come later in pre-order
            self.tail[u] = max((self.min_dur[v] + self.tail[v] for v in succs[u]), default=0.0)
        self.nodes = 0
        self.best = inf
        self.best_plan: list[tuple[int, int, float, float]] | None = None

    # The list schedule: what the search starts from, and the whole plan when the budget is 0.
    def list_schedule(self) -> None:
        free = [r.free_at for r in self.robots]
        pos = [-1] * self.k
        ends = [0.0] * self.n
        mask, span, plan = 0, 0.0, []
        while mask != (1 << self.n) - 1:
            # Earliest start first (the dispatch order), then the longest chain behind, then the earliest
            # finish: who gets a step is who ends it first.
            tail = self.tail
            steps = [(start, -tail[u], end, r, u) for end, start, r, u in self._next_steps(mask, pos, free, ends)]
            if not steps:
                return  # some leaf nobody can do: no plan in this resolution
            start, _, end, r, u = min(steps)
            mask |= 1 << u
            free[r], pos[r], ends[u] = end, u, end
            span = max(span, end)
            plan.append((r, u, start, end))
        if span < self.best - EPS:
            self.best, self.best_plan = span, plan

    def _next_steps(self, mask: int, pos: list[int], free: list[float], ends: list[float],
                    after: tuple[float, int, int] = FIRST) -> list[tuple[float, float, int, int]]:
        """Every step that may come next, as (end, start, robot, leaf): each leaf not in ``mask`` whose
        predecessors are, by each robot that can do it, as early as the robot and the predecessors allow,
        dispatched after the step ``after`` (start, robot, leaf) in (start, robot, leaf) order, so that the
        search meets each schedule once (the list schedule, from :data:`FIRST`, sees them all)."""
        steps = []
        last_start, last_r, last_u = after
        too_early = last_start - EPS
        for u in range(self.n):
            if mask >> u & 1 or (self.pred_mask[u] & mask) != self.pred_mask[u]:
                continue
            ready = max([self.release[u]] + [ends[p] for p in self.preds[u]])
            for r in range(self.k):
                start = max(free[r], ready)
                # Not before ``after``: an earlier start, or the same start and (r, u) <= (last_r, last_u).
                if start < too_early or ((r < last_r or (r == last_r and u <= last_u))
                                         and abs(start - last_start) <= EPS):
                    continue
                end = start + self.dur[r][pos[r] + 1][u]
                if end < math.inf:
                    steps.append((end, start, r, u))
        return steps

    def search(self, budget: int) -> bool:
        """Branch and bound from the incumbent; True if it finished within ``budget`` nodes."""
        self._budget = budget
        self._exhausted = False
        if self.n:
            self._dfs(0, [-1] * self.k, [r.free_at for r in self.robots], [0.0] * self.n, FIRST, 0.0, [])
        return not self._exhausted

    def _bound(self, mask: int, free: list[float], ends: list[float], last_start: float, span: float) -> float:
        bound, work = span, sum(max(f, last_start) for f in free)
        earliest = max(min(free), last_start)
        est = [0.0] * self.n
        for u in range(self.n):
            if mask >> u & 1:
                continue
            e = max(earliest, self.release[u])
            for p in self.preds[u]:
                e = max(e, ends[p] if mask >> p & 1 else est[p] + self.min_dur[p])
            est[u] = e
            bound = max(bound, e + self.min_dur[u] + self.tail[u])
            work += self.min_dur[u]
        return max(bound, work / self.k)

    def _dfs(self, mask: int, pos: list[int], free: list[float], ends: list[float],
             last: tuple[float, int, int], span: float, plan: list) -> None:
        self.nodes += 1
        if mask == (1 << self.n) - 1:
            if span < self.best - EPS:
                self.best, self.best_plan = span, list(plan)
            return
        if self.nodes > self._budget:
            self._exhausted = True
            return
        if self._bound(mask, free, ends, last[0], span) >= self.best - EPS:
            return
        options = self._next_steps(mask, pos, free, ends, last)
        options.sort()
        for end, start, r, u in options:
            if max(span, end) >= self.best - EPS:
                continue
            old = pos[r], free[r], ends[u]
            pos[r], free[r], ends[u] = u, end, end
            plan.append((r, u, start, end))
            self._dfs(mask | 1 << u, pos, free, ends, (start, r, u), max(span, end), plan)
            plan.pop()
            pos[r], free[r], ends[u] = old
            if self._exhausted:
                return


def _least_durations(tree: TaskTree, done: frozenset[str], robots: list[RobotAt], model: StepModel) -> dict[str, float]:
    """Each open leaf's shortest duration, by any robot from where it is or from where one of its steps
    ends (a robot never starts from a teammate's position): ranks OR choices."""
    open_leaves = [leaf for leaf in tree.leaves if leaf.id not in done]
    starts = {r.name: list(dict.fromkeys([tuple(r.position)] + [tuple(model.end_position(r.name, leaf))
                                                                for leaf in open_leaves])) for r in robots}
    return {leaf.id: min(model.duration(r.name, p, leaf) for r in robots for p in starts[r.name])
            for leaf in open_leaves}


def plan(tree: TaskTree, done: Iterable[str], running: Mapping[str, tuple[str, float]], robots: list[RobotAt],
         model: StepModel, can_do: Callable[[str, Behaviour], bool] = lambda robot, leaf: True,
         budget: int = DEFAULT_BUDGET) -> Plan | None:
    """The team's best plan for the rest of the tree found within ``budget`` search nodes.

    ``done``: leaf ids done on the team; ``running``: leaf id -> (robot, expected end) for steps held or
    under way; ``robots``: every live robot of the team, busy ones with the position and time at which
    they will be free. ``can_do(robot, leaf)``: the robot's abilities. Deterministic: equal inputs give
    equal plans (ties go to the robot listed first, then the leaf first in pre-order). None when the
    robots listed cannot complete the tree.
    """
    done = frozenset(done)
    robots = list(robots)
    if not robots:
        return None
    least = _least_durations(tree, done, robots, model)
    options = resolutions(tree.root, done, done | frozenset(running), cap=MAX_RESOLUTIONS, work=least)
    searches = []
    durations = _Durations(tree, robots, model, can_do)
    for leaves in options.options:
        open_ids = sorted((i for i in leaves if i not in running), key=lambda i: tree.by_id[i].index)
        search = _Search(tree, open_ids, {i: running[i][1] for i in leaves if i in running}, robots, durations,
                         tree.predecessors(leaves))
        search.list_schedule()
        searches.append(search)
    # Search the resolutions best list schedule first, sharing the incumbent and the budget.
    searches.sort(key=lambda s: s.best)
    best_span, best_search, best_steps = math.inf, None, None
    nodes, exact = 0, not options.truncated
    for search in searches:
        if search.best_plan is not None and search.best < best_span - EPS:
            best_span, best_search, best_steps = search.best, search, search.best_plan
        if nodes >= budget:
            exact = False
            continue
        search.best, search.best_plan = best_span, None
        exact = search.search(budget - nodes) and exact
        nodes += search.nodes
        if search.best_plan is not None:
            best_span, best_search, best_steps = search.best, search, search.best_plan
    if best_search is None or best_steps is None:
        return None
    steps = tuple(sorted((Step(robots[r].name, best_search.ids[u], start, end) for r, u, start, end in best_steps),
                         key=lambda s: (s.start, s.robot, s.leaf)))
    makespan = max([end for _, end in running.values()] + [s.end for s in steps], default=0.0)
    return Plan(steps, makespan, exact, nodes)


# --- the choice: what the controller asks -------------------------------------------------------------------
@dataclass(frozen=True)
class Choice:
    """The leaf to claim and the claim's priority value (``Priority.of(potential, robot)``: higher wins)."""

    leaf: Behaviour
    potential: float


@dataclass(frozen=True)
class View:
    """What a free robot knows when it chooses: the team's shared state and its own.

    ``done`` and ``held`` map leaf ids to the robot that did or holds them (claims granted, steps under
    way); ``candidates`` are the leaves this robot may claim now (over the threshold, allowed, its
    potential over 0), in pre-order; ``able`` the open leaves it could do at all (its potential over 0).
    """

    now: float  # the team clock: what plans are made in
    wall: float  # wall-clock seconds (monotonic): what waiting for a teammate is bounded in
    position: Point  # this robot's gripper
    teammates: tuple[str, ...]  # the live ones
    done: Mapping[str, str]
    held: Mapping[str, str]
    candidates: tuple[Behaviour, ...]
    able: frozenset[str]


class Allocator(Protocol):
    """The seam in the controller: told what happens every cycle, asked when the robot is free."""

    mode: str  # the name ControllerParams.allocation gives it
    plans: int  # plans computed so far
    fallbacks: int  # choices the paper's rule made for it

    def observe(self, now: float, done: Mapping[str, str], held: Mapping[str, str]) -> None: ...

    def choose(self, view: View) -> Choice | None: ...


class NearestFirst:
    """The paper's rule: the candidate with the highest potential, which is also the claim's priority."""

    mode = "paper"
    plans = fallbacks = 0  # it never plans

    def observe(self, now: float, done: Mapping[str, str], held: Mapping[str, str]) -> None:
        pass

    def choose(self, view: View) -> Choice | None:
        leaf = activation.best_candidate(list(view.candidates))
        return None if leaf is None else Choice(leaf, leaf.state.activation_potential)


def plan_priority(makespan: float) -> float:
    """A claim's priority from the plan it comes from: the sooner that plan ends the team's work, the higher."""
    return 1.0 / (1.0 + max(makespan, 0.0))


@dataclass
class _Teammate:
    position: Point  # where it is, or was when it started what it holds
    holding: str | None = None
    since: float = 0.0  # when this robot first saw the hold


class LookAhead:
    """Plan the team's rest of the work from the shared state; take this robot's own first step.

    What a robot must know of a teammate it learns from the claim rule's own messages: where it is (its
    start, then the end position of the last step it was seen to finish) and what it holds since when
    (the hold's first sight here plus the model's duration is when it will be free). A teammate late on
    that estimate by ``x`` is expected ``x`` later still, so a stalled robot is planned around.

    Plans are recomputed when the shared state changes or a teammate is late; in between, a free robot's
    cycle costs one comparison. The claim's priority is :func:`plan_priority` of the plan's end, so when
    two robots' views differ and both claim a step, the one whose plan ends the work sooner wins.

    Two guards keep it live and cheap. A robot the plan tells to wait while it expects a teammate to
    take a step at once waits ``stall_s`` of wall time at most (what it waits out is the teammate's loop
    and messages, as with claim timeouts); if the teammate has not claimed the step by then (its view
    differs, or it gave the step up after failures) the robot makes the paper's choice. And while more
    than ``max_open`` steps are left, it makes the paper's choice too: the plan would cost too much per
    decision, and a tree's last steps are where looking ahead decides the makespan.
    """

    mode = "lookahead"

    def __init__(self, robot: str, tree: TaskTree, model: StepModel, starts: Mapping[str, Point],
                 can_do: Callable[[str, Behaviour], bool] = lambda robot, leaf: True,
                 budget: int = DEFAULT_BUDGET, stall_s: float = STALL_S, max_open: int = MAX_OPEN_LEAVES):
        self.robot, self.tree, self.model = robot, tree, model
        self.can_do = can_do
        self.budget, self.stall_s, self.max_open = budget, stall_s, max_open
        self.mates = {name: _Teammate(tuple(position)) for name, position in starts.items() if name != robot}
        self._done_seen: set[str] = set()
        self._key: tuple | None = None
        self._plan: Plan | None = None
        self._valid_until = -math.inf
        self._due_since: float | None = None
        self._too_big = False
        self.plans = 0  # how many plans were computed (a cost figure)
        self.fallbacks = 0  # choices made by the paper's rule after a stall

    def observe(self, now: float, done: Mapping[str, str], held: Mapping[str, str]) -> None:
        if len(done) != len(self._done_seen):
            for leaf_id, robot in done.items():  # in the order learnt: the last one is where it stands
                if leaf_id not in self._done_seen:
                    self._done_seen.add(leaf_id)
                    mate = self.mates.get(robot)
                    if mate is not None:
                        mate.position = self.model.end_position(robot, self.tree.by_id[leaf_id])
        holding: dict[str, str] = {}
        for leaf_id, robot in sorted(held.items()):
            holding.setdefault(robot, leaf_id)
        for name, mate in self.mates.items():
            leaf_id = holding.get(name)
            if leaf_id != mate.holding:  # a new hold starts its clock; a released one leaves it where it was
                mate.holding, mate.since = leaf_id, now

    def _team(self, view: View) -> tuple[list[RobotAt], dict[str, tuple[str, float]]]:
        robots = [RobotAt(self.robot, tuple(view.position), view.now)]
        running: dict[str, tuple[str, float]] = {}
        for name in view.teammates:
            mate = self.mates.get(name)
            if mate is None:
                continue
            if mate.holding is None:
                robots.append(RobotAt(name, mate.position, view.now))
                continue
            leaf = self.tree.by_id[mate.holding]
            free_at = mate.since + self.model.duration(name, mate.position, leaf)
            if free_at < view.now:
                free_at = view.now + (view.now - free_at)
            running[leaf.id] = (name, free_at)
            robots.append(RobotAt(name, self.model.end_position(name, leaf), free_at))
        robots.sort(key=lambda r: r.name)  # the same order on every robot: ties go alike
        return robots, running

    def _abilities(self, able: frozenset[str]) -> Callable[[str, Behaviour], bool]:
        def can_do(robot: str, leaf: Behaviour) -> bool:
            return leaf.id in able if robot == self.robot else self.can_do(robot, leaf)
        return can_do

    def choose(self, view: View) -> Choice | None:
        self.observe(view.now, view.done, view.held)
        key = (len(view.done), tuple(sorted(view.held.items())), view.teammates, view.able)  # done only grows
        if key != self._key or view.now >= self._valid_until:
            if key != self._key:
                self._due_since = None
            self._key = key
            left = open_steps(self.tree.root, frozenset(view.done), frozenset(view.done) | frozenset(view.held))
            self._too_big = left > self.max_open
            if self._too_big:
                self._plan, self._valid_until = None, math.inf
                return NearestFirst().choose(view)
            robots, running = self._team(view)
            self._plan = plan(self.tree, view.done, running, robots, self.model, self._abilities(view.able),
                              self.budget)
            self.plans += 1
            # Until the state changes, the plan stays right unless a teammate is late on the expected
            # end of its step: then it is planned again, the teammate expected later.
            self._valid_until = min((end for _, end in running.values() if end > view.now + EPS), default=math.inf)
        if self._too_big:
            return NearestFirst().choose(view)
        if self._plan is None:
            return self._fallback(view)
        mine = self._plan.first_step_of(self.robot)
        if mine is not None and mine.start <= view.now + 1e-6:
            leaf = self.tree.by_id[mine.leaf]
            self._due_since = None
            if leaf in view.candidates:
                return Choice(leaf, plan_priority(self._plan.makespan))
            return None  # not over the threshold yet: next cycle
        filler = self._gap_filler(view)
        if filler is not None:
            return Choice(filler, plan_priority(self._plan.makespan))
        due = any(s.start <= view.now + 1e-6 and s.robot != self.robot for s in self._plan.steps)
        if not due:
            return None
        if self._due_since is None:
            self._due_since = view.wall
        if view.wall - self._due_since <= self.stall_s:
            return None
        return self._fallback(view)

    def _gap_filler(self, view: View) -> Behaviour | None:
        """A step the plan gives a teammate later that this robot, idle now, can do at once and finish no
        later than the plan has it end, with its own next step still ending on time; None if there is none.

        Many schedules end the team's work at the same time, and the planner, which minimises only that
        time, may pick one that leaves a free robot standing by a step it could do now (the step goes to a
        teammate after its current one). Taking such a step changes no end the plan counts on: its
        successors may start when planned, the robot's own next step ends when planned, and the teammate
        has one step less (under the robots' motion model every step ends with the arm at home, so the
        teammate's later steps keep their durations). Every idle robot is given such a step in turn, in
        name order, each the earliest-planned one left: every robot works the same assignment out from the
        same plan and view, so no two of them go for one step (where their views differ, the claim rule
        settles it, as it does every conflict).
        """
        plan, now = self._plan, view.now
        robots, _running = self._team(view)
        can_do = self._abilities(view.able)
        first = {r.name: plan.first_step_of(r.name) for r in robots}
        later = sorted((s for s in plan.steps if s.start > now + 1e-6 and self.tree.by_id[s.leaf] in view.candidates),
                       key=lambda s: (s.start, s.leaf))
        taken: set[str] = set()
        for robot in robots:  # sorted by name (see _team)
            own = first[robot.name]
            if robot.free_at > now + 1e-6 or (own is not None and own.start <= now + 1e-6):
                continue  # busy, or its own step is due now
            for step in later:
                leaf = self.tree.by_id[step.leaf]
                if step.leaf in taken or step.robot == robot.name or not can_do(robot.name, leaf):
                    continue
                end = now + self.model.duration(robot.name, robot.position, leaf)
                if end > step.end + EPS:
                    continue
                if own is not None:
                    after = self.model.duration(robot.name, self.model.end_position(robot.name, leaf),
                                                self.tree.by_id[own.leaf])
                    if max(end, own.start) + after > own.end + EPS:
                        continue
                if robot.name == self.robot:
                    return leaf
                taken.add(step.leaf)
                break
        return None

    def _fallback(self, view: View) -> Choice | None:
        leaf = activation.best_candidate(list(view.candidates))
        if leaf is None:
            return None
        self.fallbacks += 1
        makespan = self._plan.makespan if self._plan is not None else view.now
        return Choice(leaf, plan_priority(makespan))

