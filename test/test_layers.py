"""The package's floors: no module imports one on a higher floor, and no two rooms import each other.

A *room* is a folder of ``src/multi_robot_task_tree`` (``sim/``) or a module at its top (``scenario.py``).
:data:`FLOORS` lists them from the ground up; a room may import rooms on its own floor or below, never
above, and the rooms' imports must form no circle (two rooms on one floor may not import each other,
nor may a longer ring close). Every ``import`` statement counts, also those inside functions (a lazy
import is still a dependency); names resolved from strings (``importlib.import_module``, the behaviour
registry's ``"package.module:Name"``) are not followed. docs/api.md ("The floors") explains the order.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = "multi_robot_task_tree"
SRC = Path(__file__).resolve().parents[1] / "src" / PACKAGE

FLOORS: list[tuple[str, ...]] = [
    # the ground floor: the shared vocabulary, and the messages catkin generates from msg/ and srv/
    ("errors", "resources", "defaults", "geometry", "table", "tolerances", "checks", "camera", "objects",
     "msg", "srv"),
    ("validation",),  # reading user files
    ("tree",),  # the task tree
    ("peers",),  # ZeroMQ between robots
    ("scenario", "instances"),  # layouts: read from files, or drawn at random
    ("sim",),  # the pybullet world
    ("behaviours", "vision"),  # what a leaf does in a world; what the camera sees
    ("robot",),  # one robot's controller
    ("analysis",),  # runs read back
    ("apps",),  # robots as programs
    ("ros", "experiment"),  # the ROS nodes; run_experiment
    ("campaign",),  # the fault campaign
]
FLOOR_OF = {room: level for level, rooms in enumerate(FLOORS) for room in rooms}


def rooms_in(src: Path) -> set[str]:
    """The package's rooms: its folders that are packages and its top-level modules."""
    rooms = {path.stem for path in src.glob("*.py") if path.stem != "__init__"}
    return rooms | {path.parent.name for path in src.glob("*/__init__.py")}


def imports(src: Path, package: str = PACKAGE) -> list[tuple[str, str, str]]:
    """Every import of one room by another: (importing room, imported room, "file:line")."""
    found = []
    for path in sorted(src.rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if not parts:
            continue  # the package's own __init__
        here = parts if path.name == "__init__.py" else parts[:-1]  # the package a relative import starts in
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = [package, *here[: len(here) - (node.level - 1)]]
                    targets = [".".join(base + ([node.module] if node.module else []))]
                    if not node.module:  # "from .. import x": x may be a room
                        targets = [f"{targets[0]}.{alias.name}" for alias in node.names]
                else:
                    targets = [node.module or ""]
            else:
                continue
            for target in targets:
                names = target.split(".")
                if names[0] == package and len(names) > 1 and names[1] != parts[0]:
                    found.append((parts[0], names[1], f"{path.relative_to(src)}:{node.lineno}"))
    return found


def climbing(found: list[tuple[str, str, str]], floor_of: dict[str, int]) -> list[str]:
    return [f"{where}: {room} (floor {floor_of[room]}) imports {other} (floor {floor_of[other]})"
            for room, other, where in found
            if room in floor_of and other in floor_of and floor_of[other] > floor_of[room]]


def circles(found: list[tuple[str, str, str]]) -> list[list[str]]:
    """The rooms' strongly connected components of more than one room (Tarjan), each sorted."""
    graph: dict[str, set[str]] = defaultdict(set)
    for room, other, _ in found:
        graph[room].add(other)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(room: str) -> None:
        index[room] = low[room] = len(index)
        stack.append(room)
        on_stack.add(room)
        for other in sorted(graph[room]):
            if other not in index:
                visit(other)
                low[room] = min(low[room], low[other])
            elif other in on_stack:
                low[room] = min(low[room], index[other])
        if low[room] == index[room]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == room:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for room in sorted(graph):
        if room not in index:
            visit(room)
    return components


def test_every_room_has_its_floor():
    rooms = rooms_in(SRC)
    assert not rooms - set(FLOOR_OF), f"rooms without a floor in FLOORS: {sorted(rooms - set(FLOOR_OF))}"
    generated = {"msg", "srv"}
    assert not set(FLOOR_OF) - rooms - generated, f"FLOORS names what src/ lacks: {sorted(set(FLOOR_OF) - rooms - generated)}"


def test_no_import_climbs_a_floor():
    found = imports(SRC)
    assert len(found) > 50  # the walk sees the package's imports
    unplaced = sorted({other for _, other, _ in found} - set(FLOOR_OF))
    assert not unplaced, f"imported rooms without a floor: {unplaced}"
    problems = climbing(found, FLOOR_OF)
    assert not problems, "imports that climb:\n" + "\n".join(problems)


def test_no_two_rooms_import_each_other():
    rings = circles(imports(SRC))
    assert not rings, f"rooms that import each other, directly or round a ring: {rings}"


@pytest.fixture
def house(tmp_path):
    """A small package with a climbing import and a circle, to show the checks catch them."""
    src = tmp_path / PACKAGE
    for folder in ("low", "high", "left", "right"):
        (src / folder).mkdir(parents=True)
        (src / folder / "__init__.py").write_text("")
    (src / "low" / "a.py").write_text(f"def late():\n    from {PACKAGE}.high.b import x  # lazy, still counted\n")
    (src / "high" / "b.py").write_text("from ..low import a\nx = 1\n")
    (src / "left" / "c.py").write_text(f"import {PACKAGE}.right.d\n")
    (src / "right" / "d.py").write_text("from ..left.c import y\n")
    return src


def test_the_checks_catch_a_climbing_import_and_a_circle(house):
    found = imports(house)
    assert sorted((room, other) for room, other, _ in found) == [
        ("high", "low"), ("left", "right"), ("low", "high"), ("right", "left")]
    floors = {"low": 0, "high": 1, "left": 0, "right": 0}
    assert climbing(found, floors) == ["low/a.py:2: low (floor 0) imports high (floor 1)"]
    assert circles(found) == [["high", "low"], ["left", "right"]]
