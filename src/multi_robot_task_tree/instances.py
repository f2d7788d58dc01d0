"""Random problem instances: task trees, teams, objects, and the files they are written to.

The one generator of the project: property tests, the fault campaign and the benchmarks all draw their
instances here, so a seed names the same problem everywhere. A *case* is one plain dict a robot process
can also read as JSON: the task document (as in a task file), the robots and the objects (as in a
scenario file), its name and its size. Trees mix the registered goal kinds; objects are named O0, O1,
... in leaf order. What varies between users is the :class:`TreeShape`.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path

import yaml

from multi_robot_task_tree.table import TABLE
from multi_robot_task_tree.tree.goals import GOAL_KINDS

# Objects lie inside the table with a few cm to spare; grippers start above the table's ends.
OBJECT_X, OBJECT_Y = round(TABLE.length_x / 2 - 0.03, 3), round(TABLE.width_y / 2 - 0.05, 3)
OBJECT_Z, GRIPPER_Z = 0.65, 0.85
MIN_START_TO_PLACE_M = 0.1
MAX_WIDTH = 4  # children of one goal


@dataclass(frozen=True)
class TreeShape:
    """How random trees look: their size, depth, how often a branch stops early, goal widths."""

    min_leaves: int
    max_leaves: int
    max_depth: int  # goals nested at most this deep (the root's children are at depth 1)
    leaf_chance: float  # below the root, a node with leaves to spare stops as a leaf with this probability
    min_width: int  # a goal has min_width..4 children (1: goals of one child are drawn too)
    min_kinds: int  # goal kinds the tree must mix


# Property tests and the fault campaign: 6 to 12 leaves (7.8 on average), goals nested up to 4 deep (80% of
# the trees), goals of a single child in 80% of them.
TEAM_RUNS = TreeShape(min_leaves=6, max_leaves=12, max_depth=4, leaf_chance=0.1, min_width=1, min_kinds=1)


def random_tree(rng: random.Random, shape: TreeShape = TEAM_RUNS, name: str = "random") -> dict:
    """A random task document with ``shape.min_leaves``..``shape.max_leaves`` leaves.

    Draws a leaf budget, then splits it among each goal's children at random; a tree with fewer leaves
    or goal kinds than the shape asks is drawn again.
    """
    while True:
        root = _random_node(rng, [0], 0, rng.randint(shape.min_leaves, shape.max_leaves), shape)
        if not isinstance(root, str) and len(_kinds(root)) >= shape.min_kinds and \
                count_nodes(root)[1] >= shape.min_leaves:
            return {"name": name, "root": root}


def _random_node(rng: random.Random, counter: list[int], depth: int, budget: int, shape: TreeShape) -> object:
    if budget <= 1 or depth >= shape.max_depth or (depth > 0 and rng.random() < shape.leaf_chance):
        counter[0] += 1
        return f"PickAndPlace(O{counter[0] - 1})"
    width = rng.randint(shape.min_width, min(MAX_WIDTH, budget))
    kinds = [keyword for keyword, kind in GOAL_KINDS.items() if kind.min_children <= width]
    return {rng.choice(kinds): [_random_node(rng, counter, depth + 1, share, shape)
                                for share in _split(budget, width, rng)]}


def _split(total: int, parts: int, rng: random.Random) -> list[int]:
    cuts = sorted(rng.sample(range(1, total), parts - 1))
    return [b - a for a, b in zip([0, *cuts], [*cuts, total], strict=True)]


def _kinds(doc: object) -> set[str]:
    if isinstance(doc, str):
        return set()
    ((kind, children),) = doc.items()
    return {kind}.union(*(_kinds(c) for c in children))


def count_nodes(doc: object) -> tuple[int, int]:
    """(nodes, leaves) of a task document's root."""
    if isinstance(doc, str):
        return 1, 1
    ((_, children),) = doc.items()
    totals = [count_nodes(child) for child in children]
    return 1 + sum(t[0] for t in totals), sum(t[1] for t in totals)


def leaf_objects(doc: object) -> list[str]:
    """The objects a task document's leaves name, in leaf order."""
    if isinstance(doc, str):
        return [doc[doc.index("(") + 1: -1]]
    ((_, children),) = doc.items()
    return [obj for child in children for obj in leaf_objects(child)]


# --- teams and objects ---------------------------------------------------------------------------------
def robot_layout(n: int) -> dict[str, dict]:
    """``n`` robots at the two long ends of the table, alternating sides, spread along y.

    Up to 8 robots the bases are 0.3 m apart (a valid scenario); more robots stand closer.
    """
    per_side = math.ceil(n / 2)
    robots = {}
    for i in range(n):
        side = -1 if i % 2 == 0 else 1
        slot = i // 2
        y = round(-0.6 + 1.2 * (slot + 0.5) / per_side, 3) if per_side > 1 else 0.0
        robots[f"r{i}"] = {"base": [0.75 * side, y, 0.0], "gripper_start": [0.45 * side, y, GRIPPER_Z]}
    return robots


def place_grid(n: int, rng: random.Random) -> list[tuple[float, float]]:
    """``n`` distinct place poses at least 6 cm apart (a grid with 7 cm pitch, shuffled)."""
    pitch = 0.07 if n <= 150 else 0.03  # big cases are not scenario files: places may sit closer
    xs = [round(-OBJECT_X + pitch * k, 3) for k in range(int(2 * OBJECT_X / pitch) + 1)]
    ys = [round(-OBJECT_Y + pitch * k, 3) for k in range(int(2 * OBJECT_Y / pitch) + 1)]
    grid = [(x, y) for x in xs for y in ys]
    if n > len(grid):
        raise ValueError(f"cannot place {n} objects on the table grid of {len(grid)}")
    return rng.sample(grid, n)


def random_objects(names: list[str], rng: random.Random) -> dict[str, dict]:
    """Each object somewhere on the table at least :data:`MIN_START_TO_PLACE_M` from its place (one
    nearer would be at its place already, its step done before it starts), each place on the grid."""
    places = place_grid(len(names), rng)
    objects = {}
    for name, place in zip(names, places, strict=True):
        while True:  # redrawn only when too near: instances that never were keep their layout
            x, y = round(rng.uniform(-OBJECT_X, OBJECT_X), 3), round(rng.uniform(-OBJECT_Y, OBJECT_Y), 3)
            if math.hypot(x - place[0], y - place[1]) >= MIN_START_TO_PLACE_M:
                break
        objects[name] = {"position": [x, y, OBJECT_Z], "place": [place[0], place[1], OBJECT_Z]}
    return objects


# --- cases -----------------------------------------------------------------------------------------------
def case_of(task: dict, robots: dict[str, dict], objects: dict[str, dict], name: str, **extra: object) -> dict:
    nodes, leaves = count_nodes(task["root"])
    return {"name": name, "task": task, "robots": robots, "objects": objects, "nodes": nodes, "leaves": leaves,
            **extra}


def random_case(rng: random.Random, n_robots: int, shape: TreeShape = TEAM_RUNS, name: str = "random") -> dict:
    """A random tree of ``shape``, ``n_robots`` robots at the table's ends, objects at random on it."""
    task = random_tree(rng, shape)
    return case_of(task, robot_layout(n_robots), random_objects(leaf_objects(task["root"]), rng), name)


def write_case(case: dict, directory: Path) -> tuple[str, str]:
    """The case as a task file and a scenario file (for ``run_kinematic``)."""
    directory.mkdir(parents=True, exist_ok=True)
    task_file, scenario_file = directory / f"{case['name']}_task.yaml", directory / f"{case['name']}_scenario.yaml"
    task_file.write_text(yaml.safe_dump(case["task"], sort_keys=False))
    scenario_file.write_text(yaml.safe_dump({"name": case["name"], "robots": case["robots"],
                                             "objects": case["objects"]}, sort_keys=False))
    return str(task_file), str(scenario_file)
