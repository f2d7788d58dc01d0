"""Spreading, falloff, potentials and preconditions of each goal kind (tree/activation.py)."""

import random

import pytest

from multi_robot_task_tree.instances import random_tree
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.goals import And, Or, Then
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import Behaviour, TaskTree


def leaf(obj):
    return Behaviour("PickAndPlace", obj)


def tree_of(root):
    return TaskTree("t", root)


DEFAULT = ActivationParams()


def cycle(tree, params=DEFAULT, potentials=None):
    potentials = potentials or {}
    activation.refresh_goals(tree)
    activation.update_potentials(tree, lambda lf: potentials.get(lf.obj, 1.0))
    activation.spread_activation(tree, params)


def levels(tree):
    return {n.label: round(n.state.activation_level, 6) for n in tree.leaves}


def test_ids_are_preorder_paths_and_labels_name_leaves():
    tree = tree_of(And([Then([leaf("A"), leaf("B")]), Or([leaf("C")])]))
    assert [n.id for n in tree.nodes] == ["0", "0.0", "0.0.0", "0.0.1", "0.1", "0.1.0"]
    assert tree.by_label["PickAndPlace(B)"].id == "0.0.1"
    assert tree.root.kind == "AND" and tree.objects == ["A", "B", "C"]


def test_digest_changes_with_structure_only():
    a = tree_of(Then([leaf("A"), leaf("B")]))
    b = tree_of(Then([leaf("A"), leaf("B")]))
    c = tree_of(Then([leaf("B"), leaf("A")]))
    assert a.digest() == b.digest() != c.digest()


def test_then_feeds_only_its_first_unfinished_child():
    tree = tree_of(Then([leaf("A"), leaf("B"), leaf("C")]))
    cycle(tree)
    assert levels(tree) == {"PickAndPlace(A)": 1.0, "PickAndPlace(B)": 0.0, "PickAndPlace(C)": 0.0}
    tree.leaves[0].state.peer_done = True
    cycle(tree)
    assert levels(tree)["PickAndPlace(B)"] == 1.0
    assert levels(tree)["PickAndPlace(C)"] == 0.0
    assert [lf.obj for lf in activation.candidates(tree, ActivationParams())] == ["B"]


def test_and_splits_evenly_among_unfinished_children():
    tree = tree_of(And([leaf("A"), leaf("B"), leaf("C"), leaf("D")]))
    cycle(tree)
    assert set(levels(tree).values()) == {0.25}
    tree.leaves[0].state.peer_done = True
    cycle(tree)
    lv = levels(tree)
    assert lv["PickAndPlace(B)"] == pytest.approx(0.25 * 0.98 + 1 / 3)
    assert lv["PickAndPlace(A)"] == pytest.approx(0.25 * 0.98)  # done: no more inflow, only falloff


def test_or_feeds_all_children_until_one_is_taken_then_only_that_one():
    tree = tree_of(Or([leaf("A"), Then([leaf("B"), leaf("C")])]))
    cycle(tree)
    assert levels(tree) == {"PickAndPlace(A)": 1.0, "PickAndPlace(B)": 1.0, "PickAndPlace(C)": 0.0}
    b = tree.by_label["PickAndPlace(B)"]
    b.state.peer_active = True  # a robot took B: the OR's other branch closes
    cycle(tree)
    assert not activation.precondition(tree.by_label["PickAndPlace(A)"])
    assert activation.candidates(tree, ActivationParams()) == []
    b.state.peer_active, b.state.peer_done = False, True
    cycle(tree)
    # The taken branch goes on (C is next in it); A stays closed for good.
    assert [lf.obj for lf in activation.candidates(tree, ActivationParams())] == ["C"]


def test_or_potential_is_best_child_then_zero_once_taken():
    tree = tree_of(Or([leaf("A"), leaf("B")]))
    cycle(tree, potentials={"A": 2.0, "B": 5.0})
    assert tree.root.state.activation_potential == 5.0
    tree.leaves[0].state.peer_active = True
    cycle(tree, potentials={"A": 2.0, "B": 5.0})
    assert tree.root.state.activation_potential == 0.0


def test_and_potential_is_mean_and_then_potential_is_current_child():
    tree = tree_of(Then([And([leaf("A"), leaf("B")]), leaf("C")]))
    cycle(tree, potentials={"A": 2.0, "B": 4.0, "C": 10.0})
    and_node = tree.root.children[0]
    assert and_node.state.activation_potential == 3.0
    assert tree.root.state.activation_potential == 3.0


def test_falloff_cools_a_node_its_parent_stops_feeding():
    params = ActivationParams(falloff=0.02)
    tree = tree_of(Then([leaf("A"), leaf("B")]))
    cycle(tree, params)
    tree.leaves[0].state.peer_done = True
    for _ in range(10):
        cycle(tree, params)
    assert levels(tree)["PickAndPlace(A)"] == pytest.approx(0.98**10)


def test_deep_and_leaf_crosses_threshold_by_accumulating():
    tree = tree_of(And([leaf(f"O{i}") for i in range(12)]))  # 1/12 per cycle is below 0.1
    cycle(tree)
    assert activation.candidates(tree, ActivationParams()) == []
    cycle(tree)
    assert len(activation.candidates(tree, ActivationParams())) == 12


def test_goal_done_flags_follow_their_kind():
    tree = tree_of(And([Then([leaf("A"), leaf("B")]), Or([leaf("C"), leaf("D")])]))
    by = tree.by_label
    by["PickAndPlace(A)"].state.peer_done = True
    by["PickAndPlace(D)"].state.peer_done = True
    activation.refresh_goals(tree)
    then_node, or_node = tree.root.children
    assert or_node.state.peer_done and not then_node.state.peer_done and not tree.root.state.peer_done
    by["PickAndPlace(B)"].state.peer_done = True
    activation.refresh_goals(tree)
    assert tree.root.state.peer_done


def test_best_candidate_highest_potential_ties_to_first_in_preorder():
    tree = tree_of(And([leaf("A"), leaf("B"), leaf("C")]))
    cycle(tree, potentials={"A": 1.0, "B": 3.0, "C": 3.0})
    cycle(tree, potentials={"A": 1.0, "B": 3.0, "C": 3.0})
    best = activation.best_candidate(activation.candidates(tree, ActivationParams()))
    assert best.obj == "B"


def test_leaf_with_zero_potential_is_never_taken():
    tree = tree_of(And([leaf("A")]))
    cycle(tree, potentials={"A": 0.0})
    cycle(tree, potentials={"A": 0.0})
    assert activation.best_candidate(activation.candidates(tree, ActivationParams())) is None


def test_params_are_checked():
    with pytest.raises(ValueError):
        ActivationParams(falloff=1.5)
    with pytest.raises(ValueError):
        ActivationParams(root_activation=0)


def test_or_detour_charges_each_branch_its_extra_work_until_one_is_taken():
    # OR of a single far step (work 5) and a THEN of two near steps (work 1 + 1): the pair is cheaper.
    tree = tree_of(Or([leaf("Far"), Then([leaf("A"), leaf("B")])]))
    work = {"Far": 5.0, "A": 1.0, "B": 1.0}
    cycle(tree)
    detours = activation.or_detours(tree, lambda lf: work[lf.obj])
    assert detours == {tree.by_label["PickAndPlace(Far)"].id: 3.0}
    tree.by_label["PickAndPlace(Far)"].state.peer_active = True  # taken anyway: the OR is decided
    cycle(tree)
    assert activation.or_detours(tree, lambda lf: work[lf.obj]) == {}


def test_or_detour_counts_done_steps_as_free_and_nested_or_as_its_cheapest_child():
    tree = tree_of(Or([And([leaf("A"), leaf("B")]), Or([leaf("C"), leaf("D")])]))
    work = {"A": 2.0, "B": 2.0, "C": 3.0, "D": 10.0}
    cycle(tree)
    detours = activation.or_detours(tree, lambda lf: work[lf.obj])
    by = tree.by_label
    assert detours[by["PickAndPlace(A)"].id] == 1.0  # AND: 4 against the inner OR's 3
    assert detours[by["PickAndPlace(D)"].id] == 7.0  # inside the inner OR: 10 against 3
    assert by["PickAndPlace(C)"].id not in detours


def test_root_inflow_scales_so_the_thinnest_leaf_crosses_the_threshold():
    params = ActivationParams()
    assert activation.root_inflow(tree_of(And([leaf("A"), leaf("B")])), params) == 1.0  # the paper's value
    wide = tree_of(And([And([leaf(f"O{i}_{j}") for j in range(40)]) for i in range(25)]))  # 1000 leaves
    inflow = activation.root_inflow(wide, params)
    assert inflow == pytest.approx(0.1 / (2 * (1 / 1000)))
    for _ in range(3):
        activation.refresh_goals(wide)
        activation.spread_activation(wide, params, inflow)
    assert len(activation.candidates(wide, params)) == 1000
    unscaled = tree_of(And([And([leaf(f"O{i}_{j}") for j in range(40)]) for i in range(25)]))
    for _ in range(300):
        activation.refresh_goals(unscaled)
        activation.spread_activation(unscaled, params)  # the paper's fixed inflow of 1.0
    assert activation.candidates(unscaled, params) == []


def _goal_flags(tree):
    return [(n.state.peer_done, n.state.peer_active, n.state.active, n.state.done, n.taken) for n in tree.nodes]


@pytest.mark.parametrize("seed", range(40))
def test_refreshing_only_above_the_changed_leaves_leaves_every_goal_as_a_whole_refresh_would(seed):
    """The controller passes the leaves whose flags changed; the goals must come out as if every goal
    were derived again, through any sequence of changes (leaves done, held, released, run)."""
    rng = random.Random(seed)
    doc = random_tree(rng)
    incremental, whole = parse_task(doc), parse_task(doc)
    activation.refresh_goals(incremental)
    for _ in range(30):
        picked = rng.sample(range(len(incremental.leaves)), rng.randint(1, 3))
        for i in picked:
            flags = rng.choice([(True, False, False), (False, True, False), (False, True, True), (False, False, False)])
            for tree in (incremental, whole):
                state = tree.leaves[i].state
                state.peer_done, state.peer_active, state.active = flags
        activation.refresh_goals(incremental, [incremental.leaves[i] for i in picked])
        activation.refresh_goals(whole)
        assert _goal_flags(incremental) == _goal_flags(whole)


def test_a_change_left_out_of_the_refresh_is_not_seen():
    """The other side of the contract: a leaf changed but not passed leaves the goals above it as they
    were (so the test above can fail, and the caller must pass every change)."""
    tree = tree_of(And([Then([leaf("A")]), leaf("B")]))
    activation.refresh_goals(tree)
    then_node = tree.root.children[0]
    tree.leaves[0].state.peer_done = True
    activation.refresh_goals(tree, [])
    assert not then_node.state.peer_done and not then_node.taken
    activation.refresh_goals(tree, [tree.leaves[0]])
    assert then_node.state.peer_done and then_node.taken and not tree.root.state.peer_done
