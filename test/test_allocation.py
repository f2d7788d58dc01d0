"""The look-ahead allocation (robot/allocation.py): the plan, the choice, and the controller's seam.

The planner is checked against the benchmark's exhaustive optimum (an independent branch and bound,
itself checked against brute force in test_bench_smoke.py); the choice on small hand-made teams whose
right answer is worked out in the comments.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.cases import random_instance  # noqa: E402
from bench.schedule import Model, greedy, optimum  # noqa: E402
from multi_robot_task_tree.peers.transport import Endpoint, PeerTransport, free_ports  # noqa: E402
from multi_robot_task_tree.robot import allocation  # noqa: E402
from multi_robot_task_tree.robot.allocation import KinematicSteps, LookAhead, RobotAt, View  # noqa: E402
from multi_robot_task_tree.robot.clocks import FakeClock  # noqa: E402
from multi_robot_task_tree.robot.controller import Controller, ControllerParams  # noqa: E402
from multi_robot_task_tree.tree.loader import parse_task  # noqa: E402

Z_OBJ, Z_GRIP = 0.65, 0.85


def steps_of(case: dict) -> allocation.StepModel:
    """The case's step model as the kinematic robots plan with it (the motion model's PickAndPlaceSteps)."""
    return Model.of_case(case).steps


def task(root) -> object:
    return parse_task({"name": "t", "root": root})


def view(now, position, teammates, candidates, *, done=None, held=None) -> View:
    """The view of a robot that could do every open leaf (its potential over 0 for each)."""
    done, held = done or {}, held or {}
    tree_leaves = candidates[0].ancestors()[-1].leaves() if candidates else []
    able = frozenset(leaf.id for leaf in tree_leaves if leaf.id not in done and leaf.id not in held)
    return View(now, now, position, tuple(teammates), done, held, tuple(candidates), able)


@pytest.mark.parametrize("seed", range(3000, 3016))
def test_an_unbounded_plan_from_the_start_is_the_optimum(seed):
    case = random_instance(seed, 2 + seed % 3, 9)
    tree, model = parse_task(case["task"]), Model.of_case(case)
    robots = [RobotAt(name, start, 0.0) for name, start in model.robots.items()]
    best, _ = optimum(model, tree, greedy(model, tree))
    planned = allocation.plan(tree, set(), {}, robots, steps_of(case), budget=10**7)
    assert planned.exact
    assert planned.makespan == pytest.approx(best.makespan, abs=1e-6)
    listed = allocation.plan(tree, set(), {}, robots, steps_of(case), budget=0)
    assert not listed.exact or len(tree.leaves) == 0
    assert listed.makespan >= best.makespan - 1e-6
    # Every leaf of one OR choice is planned once, each robot's steps one after the other.
    for robot in model.robots:
        mine = sorted((s for s in planned.steps if s.robot == robot), key=lambda s: s.start)
        assert all(a.end <= b.start + 1e-9 for a, b in zip(mine, mine[1:], strict=False))
    assert len({s.leaf for s in planned.steps}) == len(planned.steps)


def chain_case():
    """r0 stands by the head of a three-step chain and, a little nearer, by a one-step branch; r1 is far.

    Nearest-first sends r0 to the short branch and leaves the chain to far r1; the plan gives r0 the chain.
    The step model is the kinematic robots' (every step ends with the gripper back at its start), the one
    the benchmark's greedy runs on too.
    """
    tree = task({"AND": [{"THEN": ["PickAndPlace(A)", "PickAndPlace(B)", "PickAndPlace(C)"]}, "PickAndPlace(D)"]})
    objects = {"A": (0.12, 0.0, Z_OBJ), "B": (0.12, 0.15, Z_OBJ), "C": (0.12, 0.3, Z_OBJ), "D": (0.05, 0.0, Z_OBJ)}
    places = {"A": (0.12, 0.1, Z_OBJ), "B": (0.12, 0.25, Z_OBJ), "C": (0.12, 0.4, Z_OBJ), "D": (0.05, -0.1, Z_OBJ)}
    starts = {"r0": (0.0, 0.0, Z_GRIP), "r1": (0.9, 0.0, Z_GRIP)}
    return tree, Model(starts, objects, places), starts, objects, places


def test_the_robot_by_a_chain_takes_the_chain_not_the_nearer_short_branch():
    tree, bench_model, starts, objects, places = chain_case()
    model = bench_model.steps
    a, d = tree.by_label["PickAndPlace(A)"], tree.by_label["PickAndPlace(D)"]
    # The benchmark's greedy (nearest first) does worse than the plan on this layout.
    nearest_first = greedy(bench_model, tree)
    assert ("r0", "PickAndPlace(D)") in [(s[0], s[1]) for s in nearest_first.steps if s[2] == 0.0]
    mind = LookAhead("r0", tree, model, starts)
    choice = mind.choose(view(0.0, starts["r0"], ["r1"], [a, d]))
    assert choice is not None and choice.leaf is a
    other = LookAhead("r1", tree, model, starts).choose(view(0.0, starts["r1"], ["r0"], [a, d]))
    assert other is not None and other.leaf is d
    # Both robots planned the same schedule, so their claims carry the same priority.
    assert other.potential == choice.potential
    assert nearest_first.makespan > mind._plan.makespan + 1.0


def reservation_case():
    """r0 is carrying Y to a place right by X and will be free at t = 3.3; r1 is free but 0.8 m from X."""
    tree = task({"AND": ["PickAndPlace(Y)", "PickAndPlace(X)"]})
    objects = {"Y": (0.0, -0.1, Z_OBJ), "X": (0.0, 0.25, Z_OBJ)}
    places = {"Y": (0.0, 0.2, Z_OBJ), "X": (0.0, 0.35, Z_OBJ)}
    starts = {"r0": (0.0, -0.1, Z_GRIP), "r1": (0.8, 0.25, Z_GRIP)}
    return tree, KinematicSteps(objects, places), starts


def test_a_free_robot_leaves_a_step_to_a_teammate_that_will_be_there_sooner():
    tree, model, starts = reservation_case()
    x, y = tree.by_label["PickAndPlace(X)"], tree.by_label["PickAndPlace(Y)"]
    r1 = LookAhead("r1", tree, model, starts)
    r1.observe(0.0, {}, {y.id: "r0"})  # r1 granted r0's claim on Y at t = 0
    # r1 would reach X at 0.5 + 8.2 s; r0, free at 3.3 s, 0.05 m away, about 4 s: r1 waits.
    assert r1.choose(view(0.5, starts["r1"], ["r0"], [x], held={y.id: "r0"})) is None
    r0 = LookAhead("r0", tree, model, starts)
    done = {y.id: "r0"}
    r0.observe(3.3, done, {})
    choice = r0.choose(view(3.3, model.places["Y"], ["r1"], [x], done=done))
    assert choice is not None and choice.leaf is x
    # Were r0 late by far more than r1's trip (expected free at now + its lateness), r1 would go itself.
    late = r1.choose(view(20.0, starts["r1"], ["r0"], [x], held={y.id: "r0"}))
    assert late is not None and late.leaf is x


def test_a_teammate_that_does_not_take_its_planned_step_is_waited_for_only_stall_s():
    tree, model, starts = reservation_case()
    x, y = tree.by_label["PickAndPlace(X)"], tree.by_label["PickAndPlace(Y)"]
    done = {y.id: "r0"}  # r0 finished Y by X: the plan gives X to r0 at once
    x.state.activation_potential = 1.0  # the paper's rule (the fallback) reads the potential
    r1 = LookAhead("r1", tree, model, starts, stall_s=1.0)
    r1.observe(3.3, done, {})
    assert r1.choose(view(3.3, starts["r1"], ["r0"], [x], done=done)) is None
    assert r1.choose(view(4.2, starts["r1"], ["r0"], [x], done=done)) is None
    fallback = r1.choose(view(4.4, starts["r1"], ["r0"], [x], done=done))
    assert fallback is not None and fallback.leaf is x and r1.fallbacks == 1


def test_equal_views_give_equal_plans_whatever_the_order_robots_are_listed_in():
    case = random_instance(3100, 4, 10)
    tree, steps = parse_task(case["task"]), steps_of(case)
    robots = [RobotAt(name, tuple(r["gripper_start"]), 0.5 * i) for i, (name, r) in enumerate(case["robots"].items())]
    first = allocation.plan(tree, set(), {}, robots, steps, budget=500)
    again = allocation.plan(tree, set(), {}, list(robots), steps, budget=500)
    assert first == again
    starts = {r.name: r.position for r in robots}
    candidates = [leaf for leaf in tree.leaves]
    choices = [LookAhead(r, tree, steps, starts, budget=500).choose(
        view(0.0, starts[r], [m for m in starts if m != r], candidates)) for r in starts]
    taken = [c.leaf.id for c in choices if c is not None]
    assert len(taken) == len(set(taken)), "two robots chose the same step from the same view"
    assert len({c.potential for c in choices if c is not None}) == 1


def test_a_big_tree_is_left_to_the_paper_rule_until_its_last_steps():
    tree = task({"AND": [f"PickAndPlace(O{i})" for i in range(allocation.MAX_OPEN_LEAVES + 1)]})
    objects = {f"O{i}": (0.05 * i, 0.0, Z_OBJ) for i in range(len(tree.leaves))}
    places = {name: (x, 0.3, z) for name, (x, _, z) in objects.items()}
    for i, leaf in enumerate(tree.leaves):
        leaf.state.activation_potential = 1.0 + (i == 3)
    mind = LookAhead("r0", tree, KinematicSteps(objects, places), {"r0": (0.0, 0.0, Z_GRIP)})
    choice = mind.choose(view(0.0, (0.0, 0.0, Z_GRIP), [], tree.leaves))
    assert choice.leaf is tree.leaves[3] and mind.plans == 0
    done = {tree.leaves[0].id: "r0"}  # one step fewer: now the plan decides
    mind.observe(1.0, done, {})
    planned = mind.choose(view(1.0, (0.0, 0.3, Z_GRIP), [], tree.leaves[1:], done=done))
    assert planned is not None and mind.plans == 1


def test_the_allocation_mode_is_checked():
    with pytest.raises(ValueError, match="allocation must be one of"):
        ControllerParams(allocation="nearest")
    (port,) = free_ports(1)
    link = PeerTransport(Endpoint("r0", "127.0.0.1", port), [])
    try:
        tree = task({"AND": ["PickAndPlace(A)"]})
        with pytest.raises(ValueError, match="'lookahead' needs its allocator"):
            Controller("r0", tree, ["r0"], link, executor=None, potential=lambda leaf, g: 1.0,
                       place_of=lambda leaf: (0.0, 0.0, 0.0), params=ControllerParams(allocation="lookahead"),
                       team_clock=FakeClock())
    finally:
        link.close()


@pytest.mark.slow  # robot processes
@pytest.mark.timeout(300)  # a hang guard, not a speed bound
def test_a_team_run_gives_the_chain_to_the_robot_by_it_and_the_paper_rule_does_not(tmp_path):
    """The chain case as real robot processes over ZeroMQ: who did what, in each mode."""
    from multi_robot_task_tree.experiment import run_kinematic
    from multi_robot_task_tree.instances import write_case

    _, _, _, objects, places = chain_case()
    shift = -0.45  # r0 stands at the table's near end, r1 at the far end (0.9 m apart, as in chain_case)
    case = {"name": "chain", "task": {"name": "chain", "root": {"AND": [
                {"THEN": ["PickAndPlace(A)", "PickAndPlace(B)", "PickAndPlace(C)"]}, "PickAndPlace(D)"]}},
            "robots": {"r0": {"base": [-0.75, 0.0, 0.0], "gripper_start": [shift, 0.0, Z_GRIP]},
                       "r1": {"base": [0.75, 0.0, 0.0], "gripper_start": [shift + 0.9, 0.0, Z_GRIP]}},
            "objects": {name: {"position": [x + shift, y, z], "place": [places[name][0] + shift, places[name][1], z]}
                        for name, (x, y, z) in objects.items()}}
    task_file, scenario_file = write_case(case, tmp_path)
    who = {}
    for mode in ("lookahead", "paper"):
        run = run_kinematic(task_file, scenario_file, real_time_factor=10.0, loop_hz=50.0, timeout=60.0,
                            extra_args={r: {"--allocation": mode} for r in case["robots"]})
        assert run["completed"] and run["violations"] == [], run["violations"]
        who[mode] = {e["behavior"]: e["robot"] for e in run["executions"]}
    assert who["lookahead"] == {"PickAndPlace(A)": "r0", "PickAndPlace(B)": "r0", "PickAndPlace(C)": "r0",
                                "PickAndPlace(D)": "r1"}
    assert who["paper"]["PickAndPlace(D)"] == "r0" and who["paper"]["PickAndPlace(A)"] == "r1"


def test_a_robot_the_plan_leaves_idle_takes_a_later_step_it_can_finish_in_time_and_the_plan_does_not_end_later():
    """Seed 5229: r0 holds O0, and the plan's own first step for free r1 is half a minute away, while
    O6 (planned for a teammate later) could be done now. r1 takes it; r1 and r2, from the same view, do
    not go for one step; and the team's plan with r1 on O6 ends no later than before."""
    from multi_robot_task_tree.tree import activation

    case = random_instance(5229, 3, 8)
    tree, steps = parse_task(case["task"]), steps_of(case)
    starts = {name: tuple(r["gripper_start"]) for name, r in case["robots"].items()}
    first = tree.leaves[0]
    held = {first.id: "r0"}
    first.state.peer_active = True
    activation.refresh_goals(tree)
    allowed = activation.allowed_leaves(tree)
    candidates = tuple(leaf for leaf in tree.leaves if leaf.id in allowed and leaf.id not in held)
    able = frozenset(leaf.id for leaf in tree.leaves if leaf.id not in held)

    def choice_of(robot):
        mind = LookAhead(robot, tree, steps, starts)
        mind.observe(0.0, {}, held)
        choice = mind.choose(View(0.5, 0.5, starts[robot], tuple(r for r in starts if r != robot), {}, held,
                                  candidates, able))
        return mind, choice

    r1, fill = choice_of("r1")
    planned = r1._plan.first_step_of("r1")
    assert fill is not None and fill.leaf.label == "PickAndPlace(O6)"
    assert planned is None or planned.leaf != fill.leaf.id  # not the plan's own step for r1: a gap filled
    _, other = choice_of("r2")
    assert other is None or other.leaf is not fill.leaf
    robots, running = r1._team(View(0.5, 0.5, starts["r1"], ("r0", "r2"), {}, held, candidates, able))
    before = allocation.plan(tree, set(), running, robots, steps).makespan
    end = 0.5 + steps.duration("r1", starts["r1"], fill.leaf)
    after_robots = [RobotAt(r.name, steps.end_position("r1", fill.leaf), end) if r.name == "r1" else r
                    for r in robots]
    after = allocation.plan(tree, set(), {**running, fill.leaf.id: ("r1", end)}, after_robots, steps).makespan
    assert after <= before + 1e-6
