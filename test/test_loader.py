"""Task files: the shipped ones load as the trees README and docs/task_files.md describe; every mistake
is located."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.goals import And, Or, Then
from multi_robot_task_tree.tree.loader import (
    MAX_DEPTH,
    MAX_NODES,
    load_task,
    node_path,
    parse_task,
)
from multi_robot_task_tree.tree.nodes import Behaviour
from multi_robot_task_tree.validation import parse_yaml_text

REPO = Path(__file__).resolve().parents[1]
TASKS = REPO / "config" / "tasks"
SANDWICH = ["Left_Bread", "Meat", "Lettuce", "Right_Bread"]


def fails(text: str) -> InputError:
    """The InputError that loading ``text`` as a task file 'task.yaml' raises."""
    with pytest.raises(InputError) as caught:
        parse_task(parse_yaml_text(text, "task.yaml"), "task.yaml")
    assert caught.value.file == "task.yaml"
    return caught.value


# ---- the shipped task files ---------------------------------------------------------------------------


@pytest.mark.parametrize("path", sorted(TASKS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_task_loads_with_a_description(path):
    tree = load_task(str(path))
    assert tree.name == path.stem
    assert tree.leaves
    text = path.read_text()
    assert "\ndescription: " in text


@pytest.mark.parametrize("name, kind", [("then", Then), ("and", And), ("or", Or)])
def test_simple_tasks_are_one_goal_over_the_sandwich_in_order(name, kind):
    tree = load_task(str(TASKS / f"{name}.yaml"))
    assert type(tree.root) is kind
    assert tree.objects == SANDWICH
    assert all(isinstance(child, Behaviour) for child in tree.root.children)


def test_tea_and_sandwich_trees_have_their_shapes():
    tea = {"THEN": ["PickAndPlace(Cup)", {"AND": ["PickAndPlace(Sugar)", "PickAndPlace(Tea)"]}]}
    sandwich = {
        "THEN": [
            "PickAndPlace(Left_Bread)",
            {"OR": ["PickAndPlace(Meat)", "PickAndPlace(Lettuce)"]},
            "PickAndPlace(Right_Bread)",
        ]
    }
    assert load_task(str(TASKS / "tea.yaml")).root.structure() == tea
    assert load_task(str(TASKS / "sandwich.yaml")).root.structure() == sandwich
    tea_time = load_task(str(TASKS / "tea_time.yaml"))
    assert tea_time.root.structure() == {"AND": [tea, sandwich]}
    assert len(tea_time.nodes) == 12 and len(tea_time.leaves) == 7


def test_block_and_flow_forms_give_the_same_tree():
    block = "name: t\nroot:\n  THEN:\n    - PickAndPlace(A)\n    - AND:\n        - PickAndPlace(B)\n        - PickAndPlace(C)\n"
    flow = "name: t\nroot: {THEN: [PickAndPlace(A), {AND: [PickAndPlace(B), PickAndPlace(C)]}]}\n"
    assert parse_task(parse_yaml_text(block)).digest() == parse_task(parse_yaml_text(flow)).digest()


def test_a_single_leaf_is_a_whole_task_and_spaces_inside_a_leaf_are_allowed():
    tree = parse_task({"name": "one", "root": " PickAndPlace( Cup ) "})
    assert isinstance(tree.root, Behaviour) and tree.root.label == "PickAndPlace(Cup)"


def test_node_path_names_nodes_the_way_errors_do():
    tree = load_task(str(TASKS / "tea_time.yaml"))
    assert node_path(tree.root) == "root"
    assert node_path(tree.by_label["PickAndPlace(Tea)"]) == "root.AND[0].THEN[1].AND[1]"
    assert node_path(tree.by_label["PickAndPlace(Lettuce)"]) == "root.AND[1].THEN[1].OR[1]"


# ---- every mistake: file, path inside it, reason ------------------------------------------------------


@pytest.mark.parametrize(
    "text, path, reason",
    [
        # node kinds
        ("name: t\nroot: {AMD: [PickAndPlace(A)]}", "root", "unknown node kind 'AMD' (did you mean 'AND'?)"),
        (
            "name: t\nroot: {then: [PickAndPlace(A)]}",
            "root",
            "unknown node kind 'then' (did you mean 'THEN'?)",
        ),
        (
            "name: t\nroot: {SEQUENCE: [PickAndPlace(A)]}",
            "root",
            "unknown node kind 'SEQUENCE'; use THEN, AND or OR",
        ),
        ("name: t\nroot: {1: [PickAndPlace(A)]}", "root", "unknown node kind 1"),
        (
            "name: t\nroot: {AND: [PickAndPlace(A), THEN]}",
            "root.AND[1]",
            "THEN must be a mapping with a list of children",
        ),
        # empty goals and wrong children
        ("name: t\nroot: {AND: []}", "root.AND", "empty goal node: AND needs at least one child"),
        ("name: t\nroot:\n  OR:\n", "root.OR", "empty goal node: OR needs at least one child"),
        (
            "name: t\nroot: {AND: [{THEN: []}]}",
            "root.AND[0].THEN",
            "empty goal node: THEN needs at least one child",
        ),
        (
            "name: t\nroot: {AND: PickAndPlace(A)}",
            "root.AND",
            "the children of AND must be a list [...], got a string",
        ),
        ("name: t\nroot: {AND: {OR: [PickAndPlace(A)]}}", "root.AND", "must be a list [...], got a mapping"),
        ("name: t\nroot: {}", "root", "exactly one key (THEN, AND or OR), got 0 keys"),
        (
            "name: t\nroot: {AND: [{THEN: [PickAndPlace(A)], OR: [PickAndPlace(B)]}]}",
            "root.AND[0]",
            "exactly one key (THEN, AND or OR), got 2 keys: 'THEN', 'OR'; write each goal as its own list entry",
        ),
        (
            "name: t\nroot: {AND: [[PickAndPlace(A)]]}",
            "root.AND[0]",
            "expected a goal node {THEN|AND|OR: [...]} or a leaf",
        ),
        ("name: t\nroot: {AND: [PickAndPlace(A), 3]}", "root.AND[1]", "got a number 3"),
        ("name: t\nroot: {AND: [PickAndPlace(A), ]}", None, None),  # trailing comma is fine YAML: one child
        ("name: t\nroot:\n  AND:\n    - PickAndPlace(A)\n    -\n", "root.AND[1]", "empty entry"),
        ("name: t\nroot:\n", "root", "empty entry"),
        # behaviours and leaves
        (
            "name: t\nroot: {THEN: [PickAndPlace(A), {AND: [PickAndPlce(B)]}]}",
            "root.THEN[1].AND[0]",
            "unknown behaviour 'PickAndPlce' (did you mean 'PickAndPlace'?); known: PickAndPlace",
        ),
        ("name: t\nroot: {AND: [pickandplace(A)]}", "root.AND[0]", "(did you mean 'PickAndPlace'?)"),
        ("name: t\nroot: {AND: [Fly(A)]}", "root.AND[0]", "unknown behaviour 'Fly'; known: PickAndPlace"),
        (
            "name: t\nroot: {AND: [PickAndPlace]}",
            "root.AND[0]",
            "malformed leaf 'PickAndPlace': expected 'Behaviour(Object)'",
        ),
        ("name: t\nroot: {AND: [PickAndPlace(A]}", "root.AND[0]", "malformed leaf 'PickAndPlace(A'"),
        ("name: t\nroot: {AND: [PickAndPlace((A))]}", "root.AND[0]", "malformed leaf"),
        ("name: t\nroot: {AND: ['(A)']}", "root.AND[0]", "malformed leaf '(A)'"),
        ("name: t\nroot: {AND: ['PickAndPlace(A) x']}", "root.AND[0]", "malformed leaf"),
        (
            "name: t\nroot: {AND: [PickAndPlace()]}",
            "root.AND[0]",
            "object name '' in 'PickAndPlace()' is not an identifier",
        ),
        ("name: t\nroot: {AND: [PickAndPlace(Left Bread)]}", "root.AND[0]", "object name 'Left Bread'"),
        (
            "name: t\nroot: {AND: [PickAndPlace(9Cup)]}",
            "root.AND[0]",
            "object name '9Cup' in 'PickAndPlace(9Cup)' is not an identifier",
        ),
        ("name: t\nroot: {AND: [PickAndPlace(A-b)]}", "root.AND[0]", "is not an identifier"),
        # the same leaf twice
        (
            "name: t\nroot: {AND: [{THEN: [PickAndPlace(A), PickAndPlace(B)]}, {OR: [PickAndPlace(B)]}]}",
            "root.AND[1].OR[0]",
            "the same leaf twice: PickAndPlace(B) is already at root.AND[0].THEN[1]",
        ),
        (
            "name: t\nroot: {AND: [PickAndPlace(A), 'PickAndPlace( A )']}",
            "root.AND[1]",
            "already at root.AND[0]",
        ),
        # top level
        (
            "name: t\nroot: {AND: [PickAndPlace(A)]}\nroots: 1",
            "roots",
            "unknown key 'roots' (did you mean 'root'?)",
        ),
        (
            "name: t\nroot: {AND: [PickAndPlace(A)]}\nauthor: me",
            "author",
            "unknown key 'author'; expected name, root, description",
        ),
        ("name: t", "", "missing key 'root'"),
        ("root: {AND: [PickAndPlace(A)]}", "", "missing key 'name'"),
        ("name: [t]\nroot: {AND: [PickAndPlace(A)]}", "name", "the task name must be 1 to 64 letters"),
        ("name: a b\nroot: {AND: [PickAndPlace(A)]}", "name", "got a string 'a b'"),
        (
            "name: t\ndescription: [x]\nroot: {AND: [PickAndPlace(A)]}",
            "description",
            "must be a string, got a list",
        ),
        ("- name: t", "", "a task file must be a mapping with keys 'name' and 'root', got a list"),
        ("just words", "", "must be a mapping with keys 'name' and 'root', got a string 'just words'"),
        ("", "", "got nothing (null)"),
        # not YAML (line and column come from the YAML parser)
        ("name: t\nroot: {AND: [PickAndPlace(A)\n", "", "not YAML: line 3, column 1"),
        ("name: t\n  root: x\n bad", "", "not YAML: line 2"),
        (
            "name: t\nroot: {AND: [*nowhere]}",
            "",
            "not YAML: line 2, column 14: found undefined alias 'nowhere'",
        ),
        (
            "name: t\nname: u\nroot: {AND: [PickAndPlace(A)]}",
            "",
            "line 2, column 1: the key 'name' appears twice (first on line 1)",
        ),
        (
            "name: t\nroot: {AND: [PickAndPlace(A)], AND: [PickAndPlace(B)]}",
            "",
            "the key 'AND' appears twice",
        ),
        (
            "name: t\nroot: !!int abc",
            "",
            "not YAML: line 2, column 7: cannot make a !!int of 'abc': invalid literal",
        ),
        (
            "name: !!int\nroot: x",
            "",
            "line 1, column 7: cannot make a !!int of '': string index out of range",
        ),
        (
            "name: !!python/object:os.system x\nroot: x",
            "",
            "not YAML: line 1, column 7: could not determine a constructor",
        ),
        (
            "date: 2001-02-30",
            "",
            "line 1, column 7: cannot make a !!timestamp of '2001-02-30': day is out of range",
        ),
    ],
)
def test_each_mistake_names_the_path_and_the_reason(text, path, reason):
    if path is None:
        parse_task(parse_yaml_text(text))
        return
    err = fails(text)
    assert err.path == path
    assert reason in err.reason
    assert str(err) == ": ".join(part for part in ("task.yaml", path, err.reason) if part)


def test_a_task_nested_too_deeply_is_refused_with_the_limit():
    deep: object = "PickAndPlace(A)"
    for _ in range(MAX_DEPTH):
        deep = {"THEN": [deep]}
    err = fails_data({"name": "t", "root": deep})
    assert f"nested too deeply: more than {MAX_DEPTH} levels" in err.reason
    assert err.path.startswith("root.THEN[0].THEN[0]")
    just_fits: object = "PickAndPlace(A)"
    for _ in range(MAX_DEPTH - 1):
        just_fits = {"THEN": [just_fits]}
    assert len(parse_task({"name": "t", "root": just_fits}).nodes) == MAX_DEPTH


def test_a_task_with_too_many_nodes_is_refused_with_the_limit():
    leaves = [f"PickAndPlace(O{i})" for i in range(MAX_NODES)]
    err = fails_data({"name": "t", "root": {"AND": leaves}})
    assert err.reason == f"the task is too large: more than {MAX_NODES} nodes"
    assert err.path == f"root.AND[{MAX_NODES - 1}]"
    assert len(parse_task({"name": "t", "root": {"AND": leaves[:-1]}}).nodes) == MAX_NODES


def test_a_goal_that_contains_itself_through_an_alias_is_refused():
    err = fails("name: t\nroot: &loop {AND: [PickAndPlace(A), *loop]}")
    assert err.path == "root.AND[1].AND" and "contains itself" in err.reason


def test_an_alias_that_repeats_a_subtree_is_the_same_leaf_twice():
    err = fails("name: t\nroot:\n  AND:\n    - &tea {THEN: [PickAndPlace(Cup)]}\n    - *tea\n")
    assert err.path == "root.AND[1].THEN[0]" and "already at root.AND[0].THEN[0]" in err.reason


def test_exponential_aliases_are_refused_without_expanding_them():
    # "billion laughs": each level doubles the tree (2**24 leaves); the walk stops at the first repeat.
    levels = 24
    lines = ["name: t", "a0: &a0 [PickAndPlace(A)]"]
    for level in range(1, levels):
        lines.append(f"a{level}: &a{level} [{{AND: *a{level - 1}}}, {{AND: *a{level - 1}}}]")
    data = parse_yaml_text("\n".join(lines) + f"\nroot: {{AND: *a{levels - 1}}}\n")
    for level in range(levels):
        del data[f"a{level}"]  # keep only the keys a task file allows, so the tree walk is what gets tested
    err = fails_data(data)
    assert "the same leaf twice: PickAndPlace(A) is already at root.AND[0]" in err.reason


def fails_data(data: object) -> InputError:
    with pytest.raises(InputError) as caught:
        parse_task(data, "task.yaml")
    return caught.value


# ---- files on disk ------------------------------------------------------------------------------------


def test_a_missing_file_is_named(tmp_path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(InputError) as caught:
        load_task(str(path))
    assert caught.value.file == str(path) and caught.value.reason == "no such file"


def test_a_directory_is_not_a_task_file(tmp_path):
    with pytest.raises(InputError, match="is a directory"):
        load_task(str(tmp_path))


def test_an_unreadable_path_is_named_with_the_system_reason(tmp_path):
    (tmp_path / "plain").write_text("x")
    with pytest.raises(InputError, match="cannot read the file: Not a directory"):
        load_task(str(tmp_path / "plain" / "task.yaml"))
    loop = tmp_path / "loop.yaml"
    loop.symlink_to(loop)
    with pytest.raises(InputError, match="cannot read the file: Too many levels of symbolic links"):
        load_task(str(loop))


def test_a_fifo_is_refused_instead_of_blocking_the_reader(tmp_path):
    fifo = tmp_path / "task.yaml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="is not a regular file"):
        load_task(str(fifo))


def test_binary_and_huge_files_are_refused(tmp_path):
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"name: t\nroot: \xff\xfe\n")
    with pytest.raises(InputError, match=r"not a UTF-8 text file \(bad byte at offset 14\)"):
        load_task(str(binary))
    huge = tmp_path / "huge.yaml"
    huge.write_text("#" * 2_000_000)
    with pytest.raises(InputError, match="the file is too large"):
        load_task(str(huge))


def test_not_yaml_on_disk_reports_file_line_and_column(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: t\nroot:\n  AND: [PickAndPlace(A)]\n  - x\n")
    with pytest.raises(InputError) as caught:
        load_task(str(path))
    assert str(caught.value).startswith(f"{path}: not YAML: line 4, column 3: ")
    assert caught.value.path == ""


@pytest.mark.slow
def test_a_yaml_mapping_nested_thousands_deep_is_an_input_error():
    with pytest.raises(InputError, match="not YAML"):
        parse_yaml_text("[" * 5000 + "]" * 5000)
