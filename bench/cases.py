"""What the benchmarks run on: task trees of a given size, and the allocation benchmark's random instances.

A *case* is the plain dict of :mod:`multi_robot_task_tree.instances` (the one generator of teams,
objects and random trees): the task document, the robots and the objects. Small cases can be written
out as real task and scenario files (``instances.write_case``) for ``run_kinematic``; big ones (more than the 64 objects a
scenario file may hold) run in :mod:`bench.robot`, which builds the same controller without the file
limits.

The sized trees are the tea-time task's two shapes repeated under one AND: ``THEN[a, AND[b, c]]`` (the tea
sub-task: 5 nodes, 3 leaves) and ``THEN[a, OR[b, c], d]`` (the sandwich: 6 nodes, 4 leaves).
"""

from __future__ import annotations

import random
from pathlib import Path

import yaml

from multi_robot_task_tree.instances import (
    TreeShape,
    case_of,
    leaf_objects,
    random_case,
    random_objects,
    robot_layout,
)

REPO = Path(__file__).resolve().parent.parent
TEA_TIME_TASK = REPO / "config" / "tasks" / "tea_time.yaml"
TEA_TIME_SCENARIO = REPO / "config" / "scenarios" / "tea_time_1.yaml"


# --- sized trees ---------------------------------------------------------------------------------------
def _leaf(counter: list[int]) -> str:
    counter[0] += 1
    return f"PickAndPlace(O{counter[0] - 1})"


def block_tree(n_nodes: int | None = None, n_leaves: int | None = None, name: str = "bench") -> dict:
    """A task document with exactly ``n_nodes`` nodes (or ``n_leaves`` leaves): tea-time shapes under one AND.

    Objects are named O0, O1, ... in leaf order.
    """
    if (n_nodes is None) == (n_leaves is None):
        raise ValueError("give exactly one of n_nodes and n_leaves")
    counter = [0]
    children: list[object] = []
    nodes, leaves = 1, 0

    def room() -> int:
        return (n_nodes - nodes) if n_nodes is not None else (n_leaves - leaves)

    tea_next = True
    while True:
        need_nodes, need_leaves = (5, 3) if tea_next else (6, 4)
        want = need_nodes if n_nodes is not None else need_leaves
        left = room()
        if left <= 0:
            break
        if left >= want + (2 if n_nodes is not None else 1) or left == want:
            if tea_next:
                children.append({"THEN": [_leaf(counter), {"AND": [_leaf(counter), _leaf(counter)]}]})
            else:
                children.append({"THEN": [_leaf(counter), {"OR": [_leaf(counter), _leaf(counter)]},
                                          _leaf(counter)]})
            nodes, leaves = nodes + need_nodes, leaves + need_leaves
            tea_next = not tea_next
            continue
        # The rest: one THEN of plain leaves (or a single leaf) fills the count exactly.
        if n_nodes is not None:
            k = left - 1 if left >= 2 else 0
            if k == 0:
                children.append(_leaf(counter))
                nodes, leaves = nodes + 1, leaves + 1
            else:
                children.append({"THEN": [_leaf(counter) for _ in range(k)]})
                nodes, leaves = nodes + k + 1, leaves + k
        else:
            children.append({"THEN": [_leaf(counter) for _ in range(left)]} if left > 1 else _leaf(counter))
            leaves += left
        break
    if not children:
        children.append(_leaf(counter))
    return {"name": name, "root": {"AND": children}}


def tea_time_case(n_robots: int = 2) -> dict:
    """The paper's task on the tea_time_1 objects; two robots are the scenario's pr2 and baxter."""
    task = yaml.safe_load(TEA_TIME_TASK.read_text())
    scenario = yaml.safe_load(TEA_TIME_SCENARIO.read_text())
    robots = scenario["robots"] if n_robots == 2 else robot_layout(n_robots)
    return case_of({"name": task["name"], "root": task["root"]}, robots, scenario["objects"], "tea_time")


def sized_case(n_nodes: int | None = None, n_robots: int = 2, *, n_leaves: int | None = None,
               seed: int = 0) -> dict:
    """A block tree of exactly ``n_nodes`` nodes (or ``n_leaves`` leaves), random object positions."""
    rng = random.Random(seed)
    task = block_tree(n_nodes=n_nodes, n_leaves=n_leaves)
    objects = random_objects(leaf_objects(task["root"]), rng)
    case = case_of(task, robot_layout(n_robots), objects, "bench")
    case["name"] = f"bench_{case['nodes']}"
    return case


def case_for(tree: str | int, n_robots: int, seed: int = 0) -> dict:
    """``"tea_time"`` or a node count."""
    return tea_time_case(n_robots) if tree == "tea_time" else sized_case(int(tree), n_robots, seed=seed)


# --- random instances (allocation quality) -------------------------------------------------------------
def allocation_shape(max_leaves: int = 8) -> TreeShape:
    """The allocation benchmark's trees: 4 to ``max_leaves`` leaves, depth up to 3, two goal kinds at least."""
    return TreeShape(min_leaves=min(4, max_leaves), max_leaves=max_leaves, max_depth=3, leaf_chance=0.3,
                     min_width=2, min_kinds=2)


def random_instance(seed: int, n_robots: int, max_leaves: int = 8) -> dict:
    """A random case for the allocation benchmark: a valid task and scenario (2 or 3 robots)."""
    return {**random_case(random.Random(seed), n_robots, allocation_shape(max_leaves), name=f"random_{seed}"),
            "seed": seed}

