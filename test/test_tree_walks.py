"""The tree's walks (``Node.completed_by``, ``Node.prerequisites``, ``TaskTree.predecessors``,
``Goal.choices`` and ``tree/resolutions.py``) against definitions that do not share their code.

Random trees come from the one instance generator, in states a team can reach (leaves taken in an order
the activation rules allow, some of them finished). Each walk is compared with a plainer statement of
what it means: completion with the flags activation derives each cycle, resolutions with the smallest
sets of leaves whose completion completes the task (brute force over subsets), predecessors with the
lowest goal two leaves share. The trees mix THEN, AND and OR with two kinds defined in tests alone, a
k-of-n one (``test_goal_kinds.AtLeastTwo``) and one whose children run right to left (below), so the
walks are shown to ask each node rather than know the kinds.
"""

from __future__ import annotations

import itertools
import random

import pytest
from test_goal_kinds import AtLeastTwo

from multi_robot_task_tree.analysis.timeline import satisfied
from multi_robot_task_tree.instances import TEAM_RUNS, TreeShape, random_tree
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.goals import register, unregister
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import Goal, Node, TaskTree
from multi_robot_task_tree.tree.resolutions import resolutions

SHAPES = {"team runs": TEAM_RUNS,
          "allocation": TreeShape(min_leaves=4, max_leaves=12, max_depth=3, leaf_chance=0.3, min_width=2, min_kinds=2)}


class Backwards(Goal):
    """Children run right to left: child k may start once children k+1.. are done."""

    kind = "BACKWARDS"

    def predecessors(self, child: Node) -> list[Node]:
        return self.children[self.children.index(child) + 1:]

    def allowed_children(self) -> list[Node]:
        if self.state.peer_done:
            return []
        return [c for c in reversed(self.children) if not c.state.peer_done][:1]

    def potential(self, allowed: list[Node]) -> float:
        return allowed[0].state.activation_potential


@pytest.fixture(params=["registered kinds", "with test kinds"])
def kinds(request):
    extra = [AtLeastTwo, Backwards] if request.param == "with test kinds" else []
    for kind in extra:
        register(kind)
    try:
        yield request.param
    finally:
        for kind in extra:
            unregister(kind.kind)


def mark(tree: TaskTree, done: set[str], taken: set[str]) -> None:
    """The team's view in the tree's flags, derived by activation as on a robot."""
    for leaf in tree.leaves:
        leaf.state.peer_done = leaf.id in done
        leaf.state.peer_active = leaf.id in taken and leaf.id not in done
    activation.refresh_goals(tree)


def reachable_state(tree: TaskTree, rng: random.Random, running: bool) -> tuple[set[str], set[str]]:
    """Leaves taken one at a time among those activation allows, each finished at once or (``running``)
    perhaps left running; stops at random or when nothing more may start."""
    done: set[str] = set()
    taken: set[str] = set()
    for _ in range(rng.randrange(len(tree.leaves) + 1)):
        mark(tree, done, taken)
        allowed = [leaf for leaf in tree.leaves if leaf.id not in taken and activation.precondition(leaf)]
        if not allowed or tree.root.state.peer_done:
            break
        leaf = rng.choice(allowed)
        taken.add(leaf.id)
        if not running or rng.random() < 0.6:
            done.add(leaf.id)
    return done, taken


def cases(kinds: str, count: int = 12):
    """(tree, done, taken, rng) for random trees of both shapes, a few reachable states each."""
    for shape_name, shape in SHAPES.items():
        for seed in range(count):
            rng = random.Random(f"{kinds} {shape_name} {seed}")
            tree = parse_task(random_tree(rng, shape))
            for running in (False, True):
                done, taken = reachable_state(tree, rng, running)
                yield tree, done, taken, rng


# --- completion -----------------------------------------------------------------------------------------
def test_completed_by_agrees_with_the_flags_activation_derives(kinds):
    for tree, done, taken, _ in cases(kinds):
        mark(tree, done, taken)
        for node in tree.nodes:
            assert node.completed_by(done) == node.state.peer_done, node
        labels = [tree.by_id[i].label for i in done]
        assert satisfied(tree, labels) == tree.root.completed_by(done)


# --- resolutions ----------------------------------------------------------------------------------------
def keeps_begun_work(tree: TaskTree, done: set[str], taken: set[str], chosen: set[str]) -> bool:
    """Under every open goal ``chosen`` works in, the children it works under keep those work has begun
    under: all of them while the goal needs more, only them once they are enough (an exclusive goal: the
    first begun child, which closes the others)."""
    for goal in tree.nodes:
        if goal.is_leaf or goal.completed_by(done):
            continue
        open_children = [c for c in goal.children if not c.completed_by(done)]
        used = [c for c in open_children if any(x.id in chosen for x in c.leaves())]
        begun = [c for c in open_children if any(x.id in taken for x in c.leaves())]
        begun = begun[:1] if goal.exclusive else begun
        wanted = goal.needed() - (len(goal.children) - len(open_children))
        if used and not (set(used) <= set(begun) if len(begun) >= wanted else set(begun) <= set(used)):
            return False
    return True


def smallest_completing_sets(tree: TaskTree, done: set[str], taken: set[str]) -> set[frozenset[str]]:
    """Brute force: every set of open leaves that completes the task together with ``done``, has no leaf
    it could do without, and keeps the work begun."""
    free = [leaf.id for leaf in tree.leaves if leaf.id not in done]
    found = set()
    for size in range(len(free) + 1):
        for subset in itertools.combinations(free, size):
            chosen = set(subset)
            if tree.root.completed_by(done | chosen) and keeps_begun_work(tree, done, taken, chosen) and not any(
                    tree.root.completed_by(done | (chosen - {x})) for x in chosen):
                found.add(frozenset(chosen))
    return found


def test_resolutions_are_the_smallest_sets_of_leaves_that_complete_the_task(kinds):
    for tree, done, taken, _ in cases(kinds, count=8):
        got = resolutions(tree.root, done, taken)
        assert not got.truncated
        assert set(got.options) == smallest_completing_sets(tree, done, taken)
        assert list(got.options) == sorted(got.options, key=sorted)  # the canonical order, no repeats
        assert len(set(got.options)) == len(got.options)


def test_each_resolution_can_be_done_in_its_order_as_activation_allows(kinds):
    """From a state with nothing running, doing a resolution's leaves whenever their predecessors are
    done never asks activation for a leaf it closes, and completes the task."""
    for tree, done, taken, _ in cases(kinds, count=8):
        if taken != done:
            continue
        for option in resolutions(tree.root, done, taken).options[:6]:
            before = tree.predecessors(option)
            finished = set(done)
            while not option <= finished:
                ready = [i for i in sorted(option - finished) if before[i] <= finished]
                assert ready, f"no leaf of {sorted(option)} is ready after {sorted(finished)}"
                mark(tree, finished, finished)
                assert activation.precondition(tree.by_id[ready[0]]), (tree.by_id[ready[0]], sorted(finished))
                finished.add(ready[0])
            assert tree.root.completed_by(finished)


def test_a_cap_keeps_the_cheapest_resolutions_and_says_it_cut(kinds):
    for tree, done, taken, rng in cases(kinds):
        work = {leaf.id: rng.uniform(0.5, 5.0) for leaf in tree.leaves}
        every = resolutions(tree.root, done, taken).options
        ranked = sorted(every, key=lambda s: (sum(work[i] for i in s), sorted(s)))
        for cap in (1, 2, 3, 5, 32):
            got = resolutions(tree.root, done, taken, cap=cap, work=work)
            assert got.truncated == (len(every) > cap)
            assert [sorted(s) for s in got.options] == [sorted(s) for s in ranked[:cap]]


def test_a_cap_on_many_alternatives():
    """Six ORs of two under an AND: 64 ways, the 32 of least work kept; a done leaf fixes its OR."""
    tree = parse_task({"name": "t", "root": {"AND": [
        {"OR": [f"PickAndPlace(A{i})", f"PickAndPlace(B{i})"]} for i in range(6)]}})
    work = {leaf.id: (1.0 if leaf.obj.startswith("A") else 2.0) + int(leaf.obj[1:]) / 10 for leaf in tree.leaves}
    assert len(resolutions(tree.root).options) == 64
    capped = resolutions(tree.root, cap=32, work=work)
    assert capped.truncated and len(capped.options) == 32
    cheapest = frozenset(leaf.id for leaf in tree.leaves if leaf.obj.startswith("A"))
    assert capped.options[0] == cheapest
    a0, b0 = tree.by_label["PickAndPlace(A0)"].id, tree.by_label["PickAndPlace(B0)"].id
    assert all(a0 not in s and b0 not in s for s in resolutions(tree.root, {b0}, {b0}).options)
    begun = resolutions(tree.root, set(), {b0}).options  # B0 running: its OR is decided, B0 still to finish
    assert len(begun) == 32 and all(b0 in s and a0 not in s for s in begun)


# --- order ----------------------------------------------------------------------------------------------
def must_precede(v: Node, u: Node) -> bool:
    """v before u: under the lowest goal the two share, v's child is a predecessor of u's."""
    above_u = [u, *u.ancestors()]
    for cv in [v, *v.ancestors()]:
        goal = cv.parent
        if goal is not None and goal in above_u:
            cu = above_u[above_u.index(goal) - 1]
            return cv in goal.predecessors(cu)
    return False


def test_predecessors_are_what_the_lowest_shared_goal_orders(kinds):
    for tree, done, taken, rng in cases(kinds, count=6):
        for option in [frozenset(leaf.id for leaf in tree.leaves),
                       *resolutions(tree.root, done, taken).options[:3]]:
            before = tree.predecessors(option)
            assert set(before) == set(option)
            for u, v in itertools.product(option, repeat=2):
                assert (v in before[u]) == must_precede(tree.by_id[v], tree.by_id[u]), (v, u)
        leaf = rng.choice(tree.leaves)
        under = {x.id for node in leaf.prerequisites() for x in node.leaves()}
        assert under == tree.predecessors({x.id for x in tree.leaves})[leaf.id]


def test_prerequisites_follow_each_kinds_own_order():
    register(Backwards)
    try:
        tree = parse_task({"name": "t", "root": {"THEN": [
            "PickAndPlace(A)", {"BACKWARDS": ["PickAndPlace(B)", {"AND": ["PickAndPlace(C)", "PickAndPlace(D)"]}]}]}})
    finally:
        unregister(Backwards.kind)
    by = {leaf.obj: leaf for leaf in tree.leaves}
    assert by["A"].prerequisites() == []
    assert [n.label for n in by["B"].prerequisites()] == ["AND 0.1.1", "PickAndPlace(A)"]
    assert [n.label for n in by["C"].prerequisites()] == ["PickAndPlace(A)"]
    ids = {obj: leaf.id for obj, leaf in by.items()}
    assert tree.predecessors(set(ids.values()))[ids["B"]] == {ids["A"], ids["C"], ids["D"]}
    assert tree.predecessors({ids["B"], ids["C"]})[ids["B"]] == {ids["C"]}
