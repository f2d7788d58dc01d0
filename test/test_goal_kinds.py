"""A new goal kind is one class and one registry entry: everything else asks the node.

``AtLeastTwo`` (``AT_LEAST_2``: any two of its children) is defined here only. Registered, it is
accepted in task files, spread and combined by activation, checked on timelines and against scenarios,
planned by the baselines, rebuilt from messages and drawn by the tree view, with no other file knowing
its name.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace

import pytest

from multi_robot_task_tree.analysis.snapshot import TreeSnapshot, tree_from_nodes
from multi_robot_task_tree.analysis.timeline import Execution, check_executions, done_time, satisfied
from multi_robot_task_tree.analysis.tree_view import render_text
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.robot.claims import conflict_sets
from multi_robot_task_tree.scenario import check_task_against_scenario, parse_scenario
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.goals import GOAL_KINDS, register, unregister
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import Goal, Node, state_fields
from multi_robot_task_tree.tree.resolutions import resolutions


class AtLeastTwo(Goal):
    """Any two children; every open child is fed until two are taken, then only those."""

    kind = "AT_LEAST_2"
    symbol = "[2]"
    shape = "hexagon"
    min_children = 2

    def needed(self) -> int:
        return 2

    def allowed_children(self) -> list[Node]:
        if self.state.peer_done:
            return []
        taken = [c for c in self.children if c.taken]
        if len(taken) >= self.needed():
            return [c for c in taken if not c.state.peer_done]
        return [c for c in self.children if not c.state.peer_done]

    def potential(self, allowed: list[Node]) -> float:
        return max(c.state.activation_potential for c in allowed)

    def work(self, child_work: Sequence[float]) -> float:
        return sum(sorted(child_work)[: self.needed()])


@pytest.fixture
def two_of_three():
    register(AtLeastTwo)
    try:
        yield parse_task({"name": "two", "root": {"THEN": [
            {"AT_LEAST_2": ["PickAndPlace(A)", "PickAndPlace(B)", "PickAndPlace(C)"]}, "PickAndPlace(D)"]}})
    finally:
        unregister(AtLeastTwo.kind)


def leaf(tree, obj):
    return tree.by_label[f"PickAndPlace({obj})"]


def test_the_loader_knows_a_kind_only_once_it_is_registered(two_of_three):
    assert two_of_three.root.children[0].kind == "AT_LEAST_2"
    with pytest.raises(InputError, match=r"AT_LEAST_2 needs at least 2 children, got 1"):
        parse_task({"name": "t", "root": {"AT_LEAST_2": ["PickAndPlace(A)"]}})
    unregister(AtLeastTwo.kind)
    assert "AT_LEAST_2" not in GOAL_KINDS
    with pytest.raises(InputError, match=r"unknown node kind 'AT_LEAST_2'.*use THEN, AND or OR"):
        parse_task({"name": "t", "root": {"AT_LEAST_2": ["PickAndPlace(A)", "PickAndPlace(B)"]}})


def test_activation_feeds_every_child_until_two_are_taken(two_of_three):
    tree, params = two_of_three, ActivationParams()

    def cycle():
        activation.refresh_goals(tree)
        activation.update_potentials(tree, lambda lf: 1.0)
        activation.spread_activation(tree, params, activation.root_inflow(tree, params))

    cycle()
    assert [lf.obj for lf in activation.candidates(tree, params)] == ["A", "B", "C"]
    leaf(tree, "A").state.peer_active = True
    leaf(tree, "B").state.peer_active = True
    cycle()
    assert not activation.precondition(leaf(tree, "C"))  # two are taken: the third closes
    assert not activation.precondition(leaf(tree, "D"))  # THEN: the goal is not complete yet
    for obj in "AB":
        leaf(tree, obj).state.peer_active, leaf(tree, obj).state.peer_done = False, True
        cycle()
        assert tree.root.children[0].state.peer_done is (obj == "B")  # complete with the second child
    assert [lf.obj for lf in activation.candidates(tree, params)] == ["D"]
    assert conflict_sets(tree)[leaf(tree, "A").id] == {leaf(tree, "A").id}  # not exclusive: no conflicts


def test_timeline_and_scenario_checks_ask_the_kind(two_of_three):
    tree = two_of_three
    goal = tree.root.children[0]
    assert satisfied(tree, ["PickAndPlace(A)", "PickAndPlace(C)", "PickAndPlace(D)"])
    assert not satisfied(tree, ["PickAndPlace(A)", "PickAndPlace(D)"])
    assert done_time(goal, {"PickAndPlace(A)": 3.0, "PickAndPlace(B)": 1.0, "PickAndPlace(C)": 2.0}) == 2.0
    runs = [Execution("r0", "PickAndPlace(B)", "B", 0.0, 1.0), Execution("r1", "PickAndPlace(C)", "C", 0.0, 2.0),
            Execution("r0", "PickAndPlace(D)", "D", 1.5, 3.0)]
    (violation,) = check_executions(tree, runs)
    assert violation.startswith("THEN order broken in THEN 0: PickAndPlace(D) on r0") and "was done at 2.00 s" in violation
    (missing,) = check_executions(tree, runs[:1], completed=True)[:1]
    assert "AT_LEAST_2 0.0 has 1 of the 2 children it needs satisfied" in missing
    robots = {"pr2": {"base": [-0.75, 0.0, 0.0], "gripper_start": [-0.45, 0.0, 0.85], "can_do": ["A", "D"]}}
    objects = {o: {"position": [0.1 * i, 0.0, 0.65], "place": [0.1 * i, 0.3, 0.65]} for i, o in enumerate("ABCD")}
    with pytest.raises(InputError, match="fewer than 2 alternatives of the AT_LEAST_2 at root.THEN.0. can be done"):
        check_task_against_scenario(tree, parse_scenario({"name": "s", "robots": robots, "objects": objects}))


def test_messages_rebuild_it_and_the_view_draws_it(two_of_three):
    nodes = [SimpleNamespace(id=n.id, label=n.label, kind=n.kind, **state_fields(n.state)) for n in two_of_three.nodes]
    rebuilt = tree_from_nodes(nodes)
    assert isinstance(rebuilt.root.children[0], AtLeastTwo) and rebuilt.digest() != ""
    text = render_text(TreeSnapshot("pr2", 0, 0.0, False, "", 0.1, rebuilt))
    assert "    [2] AT_LEAST_2 0.0" in text


def test_the_planners_choose_two_of_three(two_of_three):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from bench.schedule import Model, auction, greedy, optimum

    tree = two_of_three
    ids = {obj: leaf(tree, obj).id for obj in "ABCD"}
    assert resolutions(tree.root).options == tuple(frozenset(ids[o] for o in pair + "D") for pair in ("AB", "AC", "BC"))
    assert resolutions(tree.root, {ids["A"]}).options == tuple(frozenset(ids[o] for o in x) for x in ("BD", "CD"))
    model = Model({"r0": (-0.4, 0.0, 0.85), "r1": (0.4, 0.0, 0.85)},
                  {o: (0.1 * i, 0.0, 0.65) for i, o in enumerate("ABCD")},
                  {o: (0.1 * i, 0.3, 0.65) for i, o in enumerate("ABCD")})
    best, _ = optimum(model, tree)
    for schedule in (best, auction(model, tree), greedy(model, tree)):
        done = {tree.by_label[label].id for _, label, _, _ in schedule.steps}
        assert tree.root.completed_by(done) and len(done) == 3
        assert schedule.makespan >= best.makespan - 1e-9
