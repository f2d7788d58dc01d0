"""Task files: one YAML file describes the tree once for the whole team.

Syntax (docs/task_files.md)::

    name: tea_time
    description: Tea and a sandwich, in parallel.
    root:
      AND:
        - THEN: [PickAndPlace(Cup), {AND: [PickAndPlace(Sugar), PickAndPlace(Tea)]}]
        - THEN: [PickAndPlace(Left_Bread), {OR: [PickAndPlace(Meat), PickAndPlace(Lettuce)]}, PickAndPlace(Right_Bread)]

A goal node is a one-key mapping ``{THEN|AND|OR: [children...]}`` (the keywords of the goal kinds
registered in :mod:`multi_robot_task_tree.tree.goals`); a leaf is the string
``Behaviour(Object)``. Node ids are not written by hand: :class:`TaskTree` derives them from the
structure, so every robot that loads the file names each node alike.

Everything a user can get wrong is reported as one :class:`InputError` naming the file, the path inside
it (``root.AND[0].THEN[1]``) and the reason; reading the file and the wording of mistakes are shared
with the other loaders (:mod:`multi_robot_task_tree.validation`). The loader never lets another
exception out, whatever the input: task files come from users and must not be able to crash a robot
(test/test_loader_fuzz.py).
"""

from __future__ import annotations

import re

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.goals import GOAL_KINDS
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree
from multi_robot_task_tree.validation import (
    IDENTIFIER,
    check_keys,
    describe,
    did_you_mean,
    name_and_description,
    read_yaml,
    show,
)

# The behaviour names task files may use: the registry's names. Each is a class in behaviours/registry.py
# (its precondition, kinematic model, action and sim motion), which refuses to load if the two disagree;
# the names live here because tree/ sits below behaviours/ and does not import it.
BEHAVIOURS = {"PickAndPlace"}
TOP_LEVEL_REQUIRED = ("name", "root")
TOP_LEVEL_OPTIONAL = ("description",)

MAX_DEPTH = 32  # goal nodes nested deeper than this are surely a mistake (or an attack)
MAX_NODES = 10_000  # bounds the work of loading, and of every robot's update loop afterwards

LEAF = re.compile(r"\s*([^()\s]*)\s*\(\s*([^()]*?)\s*\)\s*")


def load_task(path: str) -> TaskTree:
    """Read and validate a task file; raises :class:`InputError` on any problem."""
    return parse_task(read_yaml(path), file=str(path))


def parse_task(data: object, file: str | None = None) -> TaskTree:
    """Build a :class:`TaskTree` from already-parsed YAML data (a mapping with ``name`` and ``root``)."""
    if not isinstance(data, dict):
        raise InputError(
            file, "", f"a task file must be a mapping with keys 'name' and 'root', got {describe(data)}"
        )
    check_keys(data, file, "", TOP_LEVEL_REQUIRED, TOP_LEVEL_OPTIONAL)
    name, _ = name_and_description(data, file, "task")
    builder = _TreeBuilder(file)
    root = builder.build(data["root"], "root", depth=1)
    return TaskTree(name, root)


class _TreeBuilder:
    """Turns the nested YAML data into nodes, remembering where each leaf was seen first."""

    def __init__(self, file: str | None):
        self.file = file
        self.count = 0
        self.first_seen: dict[str, str] = {}  # leaf label -> path where it first appeared
        self.open_goals: set[int] = set()  # ids of the goal mappings being built (a YAML alias can loop)

    def fail(self, path: str, reason: str) -> InputError:
        return InputError(self.file, path, reason)

    def build(self, data: object, path: str, depth: int) -> Node:
        self.count += 1
        if self.count > MAX_NODES:
            raise self.fail(path, f"the task is too large: more than {MAX_NODES} nodes")
        if depth > MAX_DEPTH:
            raise self.fail(path, f"the task is nested too deeply: more than {MAX_DEPTH} levels")
        if isinstance(data, str):
            return self.leaf(data, path)
        if isinstance(data, dict):
            return self.goal(data, path, depth)
        expected = f"a goal node {{{'|'.join(GOAL_KINDS)}: [...]}} or a leaf 'Behaviour(Object)'"
        if data is None:
            raise self.fail(path, f"empty entry: expected {expected}")
        raise self.fail(path, f"expected {expected}, got {describe(data)}")

    def goal(self, data: dict, path: str, depth: int) -> Node:
        if len(data) != 1:
            kinds = ", ".join(show(key) for key in data) or "none"
            raise self.fail(
                path,
                f"a goal node is a mapping with exactly one key ({kind_names()}), got {len(data)} keys: {kinds}"
                + ("; write each goal as its own list entry" if len(data) > 1 else ""),
            )
        ((kind, children),) = data.items()
        if not isinstance(kind, str) or kind not in GOAL_KINDS:
            raise self.fail(
                path, f"unknown node kind {show(kind)}{did_you_mean(kind, GOAL_KINDS)}; use {kind_names()}"
            )
        here = f"{path}.{kind}"
        goal_kind = GOAL_KINDS[kind]
        if children is None or children == []:
            raise self.fail(here, f"empty goal node: {kind} needs at least one child")
        if not isinstance(children, list):
            raise self.fail(here, f"the children of {kind} must be a list [...], got {describe(children)}")
        if len(children) < goal_kind.min_children:
            raise self.fail(here, f"{kind} needs at least {goal_kind.min_children} children, got {len(children)}")
        if id(children) in self.open_goals:
            raise self.fail(here, "the goal contains itself (through a YAML alias '*')")
        self.open_goals.add(id(children))
        nodes = [self.build(child, f"{here}[{i}]", depth + 1) for i, child in enumerate(children)]
        self.open_goals.discard(id(children))
        return goal_kind(nodes)

    def leaf(self, text: str, path: str) -> Behaviour:
        if text.strip() in GOAL_KINDS:
            raise self.fail(
                path, f"{text.strip()} must be a mapping with a list of children: {{{text.strip()}: [...]}}"
            )
        match = LEAF.fullmatch(text)
        if match is None or not match.group(1):
            raise self.fail(
                path, f"malformed leaf {show(text)}: expected 'Behaviour(Object)', e.g. 'PickAndPlace(Cup)'"
            )
        behaviour, obj = match.groups()
        if behaviour not in BEHAVIOURS:
            known = ", ".join(sorted(BEHAVIOURS))
            raise self.fail(
                path,
                f"unknown behaviour {show(behaviour)}{did_you_mean(behaviour, BEHAVIOURS)}; known: {known}",
            )
        if not IDENTIFIER.fullmatch(obj):
            raise self.fail(
                path,
                f"object name {show(obj)} in {show(text)} is not an identifier "
                "(a letter or '_', then letters, digits or '_', at most 64)",
            )
        label = f"{behaviour}({obj})"
        if label in self.first_seen:
            raise self.fail(path, f"the same leaf twice: {label} is already at {self.first_seen[label]}")
        self.first_seen[label] = path
        return Behaviour(behaviour, obj)


def kind_names() -> str:
    """The goal keywords for messages: ``THEN, AND or OR``."""
    names = list(GOAL_KINDS)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def node_path(node: Node) -> str:
    """Where a node sits in its task file, in the loader's notation: ``root.AND[0].THEN[1]``.

    Node ids (``0.0.1``) are for machines; messages to users use the path they would look for.
    """
    steps = []
    while node.parent is not None:
        position = node.id.rsplit(".", 1)[-1]  # ids are dotted positions (tree/nodes.py)
        steps.append(f".{node.parent.kind}[{position}]")
        node = node.parent
    return "root" + "".join(reversed(steps))
