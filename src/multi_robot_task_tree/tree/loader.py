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
it (``root.AND[0].THEN[1]``) and the reason. The loader never lets another exception out, whatever the
input: task files come from users and must not be able to crash a robot (test/test_loader_fuzz.py).
"""

from __future__ import annotations

import difflib
import os
import re
import stat

import yaml

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.goals import GOAL_KINDS
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree

# The behaviour names task files may use: the registry's names. Each is a class in behaviours/registry.py
# (its precondition, kinematic model, action and sim motion), which refuses to load if the two disagree;
# the names live here because tree/ sits below behaviours/ and does not import it.
BEHAVIOURS = {"PickAndPlace"}
TOP_LEVEL_REQUIRED = ("name", "root")
TOP_LEVEL_OPTIONAL = ("description",)

MAX_DEPTH = 32  # goal nodes nested deeper than this are surely a mistake (or an attack)
MAX_NODES = 10_000  # bounds the work of loading, and of every robot's update loop afterwards
MAX_FILE_BYTES = 1_000_000

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
TASK_NAME = re.compile(r"[A-Za-z0-9_.-]{1,64}")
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
    name = data["name"]
    if not isinstance(name, str) or not TASK_NAME.fullmatch(name):
        raise InputError(
            file,
            "name",
            f"the task name must be 1 to 64 letters, digits, '_', '.' or '-', got {describe(name)}",
        )
    if "description" in data and not isinstance(data["description"], str):
        raise InputError(file, "description", f"must be a string, got {describe(data['description'])}")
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


# ---- helpers shared with scenario.py -----------------------------------------------------------------


def read_yaml(path: str) -> object:
    """Read a YAML file safely; every failure (missing, unreadable, not YAML) becomes an InputError."""
    file = str(path)
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise InputError(file, "", "is a directory, not a file")
        if not stat.S_ISREG(mode):  # a FIFO or a device would block the reader or never end
            raise InputError(file, "", "is not a regular file")
        with open(path, "rb") as stream:
            raw = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise InputError(file, "", "no such file") from None
    except OSError as err:
        raise InputError(file, "", f"cannot read the file: {err.strerror or err}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputError(file, "", f"the file is too large: more than {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(file, "", f"not a UTF-8 text file (bad byte at offset {err.start})") from None
    return parse_yaml_text(text, file)


def parse_yaml_text(text: str, file: str | None = None) -> object:
    """``yaml.safe_load`` with its errors turned into InputError (with line and column where YAML gives them)."""
    try:
        return yaml.load(text, Loader=_UniqueKeySafeLoader)  # a SafeLoader subclass: plain data only
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = err.problem or err.context or "syntax error"
        raise InputError(file, "", f"not YAML: {where}{problem}") from None
    except yaml.YAMLError as err:
        raise InputError(file, "", f"not YAML: {one_line(str(err))}") from None
    except RecursionError:
        raise InputError(file, "", "not YAML this loader accepts: nested too deeply") from None
    except Exception as err:  # a backstop: PyYAML is third-party code run on user input
        raise InputError(
            file, "", f"not YAML this loader accepts: {one_line(str(err)) or type(err).__name__}"
        ) from None


class _UniqueKeySafeLoader(yaml.SafeLoader):
    """yaml.SafeLoader (plain data only, no Python objects) that refuses a key given twice.

    Plain safe_load keeps the last of two equal keys without a word, so ``name: a`` then ``name: b``
    or two ``THEN:`` keys would silently lose half of what the user wrote.
    """

    def construct_object(self, node: yaml.Node, deep: bool = False) -> object:
        # PyYAML's constructors raise plain ValueError/IndexError for '!!int abc', a bare '!!int' or the
        # date 2001-02-30; turning them into a YAML error here keeps the line and column for the user.
        try:
            return super().construct_object(node, deep=deep)
        except (yaml.YAMLError, RecursionError):
            raise
        except Exception as err:  # third-party code run on user input: any failure is the input's
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            value = f" {show(node.value)}" if isinstance(node, yaml.ScalarNode) else ""
            reason = one_line(str(err)) or type(err).__name__
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot make a {tag} of{value}: {reason}", node.start_mark
            ) from None

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[object, yaml.Node] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue  # the base class reports unhashable keys
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                first = seen[key].start_mark.line + 1
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"the key {show(key)} appears twice (first on line {first})",
                    key_node.start_mark,
                )
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def check_keys(
    data: dict, file: str | None, path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> None:
    """Refuse missing and unknown keys of a mapping, suggesting the nearest known key for a typo."""
    known = (*required, *optional)
    for key in data:
        if key not in known:
            expected = ", ".join(known)
            raise InputError(
                file,
                join(path, key),
                f"unknown key {show(key)}{did_you_mean(key, known)}; expected {expected}",
            )
    for key in required:
        if key not in data:
            raise InputError(file, path, f"missing key {show(key)}")


def join(path: str, key: object) -> str:
    text = key if isinstance(key, str) else show(key)
    return f"{path}.{text}" if path else text


def did_you_mean(word: object, choices) -> str:
    """' (did you mean 'X'?)' for a near miss, case-insensitively; '' when nothing is close."""
    if not isinstance(word, str):
        return ""
    by_lower = {choice.lower(): choice for choice in choices}
    close = difflib.get_close_matches(word.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {show(by_lower[close[0]])}?)" if close else ""


def show(value: object, limit: int = 60) -> str:
    """A short repr for messages: long or nested values must not flood the terminal."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):  # self-referencing data from YAML anchors
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe(value: object) -> str:
    """The kind of a YAML value in the user's words, with the value itself."""
    names = {
        dict: "a mapping",
        list: "a list",
        str: "a string",
        bool: "a boolean",
        int: "a number",
        float: "a number",
    }
    if value is None:
        return "nothing (null)"
    kind = names.get(type(value), f"a {type(value).__name__}")
    return f"{kind} {show(value)}"


def one_line(text: str) -> str:
    return " ".join(text.split())[:200]
