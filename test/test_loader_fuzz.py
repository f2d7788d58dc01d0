"""Fuzzing the task and scenario loaders (bad input, tried on purpose).

Whatever a file holds, loading it either succeeds or raises InputError with a message; never another
exception, never a hang (each example runs under a hypothesis deadline).
"""

from __future__ import annotations

import itertools
import os
import tempfile
from datetime import timedelta

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.scenario import check_task_against_scenario, load_scenario, parse_scenario
from multi_robot_task_tree.tree.loader import load_task, parse_task
from multi_robot_task_tree.validation import parse_yaml_text

pytestmark = pytest.mark.slow  # thousands of hypothesis examples

FUZZ = settings(
    max_examples=300,
    deadline=timedelta(seconds=2),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

WORDS = [
    "name", "root", "description", "THEN", "AND", "OR", "then", "robots", "objects", "pr2", "baxter",
    "base", "gripper_start", "can_do", "position", "place", "Cup", "Tea", "Sugar", "PickAndPlace",
    "PickAndPlace(Cup)", "PickAndPlace(Tea)", "PickAndPlace(Sugar)", "PickAndPlace(", "Fly(Cup)", "()",
]  # fmt: skip

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(WORDS),
    st.text(max_size=20),
    st.binary(max_size=8),
)
keys = st.one_of(st.sampled_from(WORDS), st.text(max_size=8), st.integers(-3, 3), st.none(), st.booleans())
structures = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5),
        st.dictionaries(keys, inner, max_size=5),
    ),
    max_leaves=40,
)
coordinates = st.lists(st.one_of(st.floats(-1, 1), st.integers(-2, 2), st.sampled_from(WORDS)), max_size=4)


def only_input_error(call, *args) -> object:
    """Run ``call``; any exception other than InputError fails the test. Returns the result or the error."""
    try:
        return call(*args)
    except InputError as err:
        message = str(err)
        assert err.reason and err.reason in message
        assert len(message) < 4000, "messages stay readable"
        return err


@FUZZ
@given(structures)
def test_parse_task_on_any_structure_raises_only_input_error(data):
    only_input_error(parse_task, data, "fuzz.yaml")


@FUZZ
@given(st.fixed_dictionaries({"name": st.sampled_from(["t", "x y", 3]), "root": structures}))
def test_parse_task_on_task_shaped_structures_raises_only_input_error(data):
    only_input_error(parse_task, data, "fuzz.yaml")


@FUZZ
@given(structures)
def test_parse_scenario_on_any_structure_raises_only_input_error(data):
    only_input_error(parse_scenario, data, "fuzz.yaml")


robot_specs = st.dictionaries(
    st.sampled_from(["base", "gripper_start", "can_do", "gripper"]),
    st.one_of(coordinates, st.lists(st.sampled_from(WORDS), max_size=3), scalars),
    max_size=4,
)
object_specs = st.dictionaries(st.sampled_from(["position", "place", "pose"]), coordinates, max_size=3)


@FUZZ
@given(
    st.fixed_dictionaries(
        {
            "name": st.sampled_from(["s", ""]),
            "robots": st.dictionaries(
                st.sampled_from(["pr2", "baxter", "r 1", "a"]), robot_specs, max_size=3
            ),
            "objects": st.dictionaries(
                st.sampled_from(["Cup", "Tea", "Sugar", "9x"]), object_specs, max_size=3
            ),
        }
    ),
    st.one_of(structures, st.just(None)),
)
def test_parse_scenario_on_scenario_shaped_structures_and_the_task_check(data, task_data):
    scenario = only_input_error(parse_scenario, data, "fuzz.yaml")
    tree = only_input_error(parse_task, {"name": "t", "root": task_data}, "task.yaml")
    if not isinstance(scenario, InputError) and not isinstance(tree, InputError):
        only_input_error(check_task_against_scenario, tree, scenario)


YAML_TOKENS = [
    "name: ", "root: ", "robots: ", "objects: ", "{", "}", "[", "]", "- ", ", ", ": ", "? ", "\n", "  ", "\t",
    "AND", "THEN", "OR", "PickAndPlace(Cup)", "PickAndPlace(Tea)", "&a ", "*a", "*b", "<<: *a", "!!int ", "!!set ",
    "!!binary ", "!!python/object/apply:os.system ", "!!float ", "'", '"', "|", ">", "#", "---", "...", "%YAML 1.1",
    "2001-02-30", "1e400", ".nan", "0x1F", "~", "\u00e9", "\x00", "\ufeff", "1:60", "[0.3, 0.2, 0.65]",
]  # fmt: skip
yaml_ish_text = st.lists(st.sampled_from(YAML_TOKENS), max_size=60).map("".join)


@FUZZ
@given(st.one_of(yaml_ish_text, st.text(max_size=200)))
def test_any_text_is_task_or_input_error(text):
    data = only_input_error(parse_yaml_text, text, "fuzz.yaml")
    if not isinstance(data, InputError):
        only_input_error(parse_task, data, "fuzz.yaml")
        only_input_error(parse_scenario, data, "fuzz.yaml")


@settings(FUZZ, max_examples=150)
@given(st.one_of(yaml_ish_text, st.binary(max_size=200)))
def test_load_task_and_load_scenario_on_any_file(content):
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "fuzz.yaml")
        with open(path, "wb") as stream:
            stream.write(content if isinstance(content, bytes) else content.encode("utf-8", "surrogatepass"))
        for loader in (load_task, load_scenario):
            result = only_input_error(loader, path)
            if isinstance(result, InputError):
                assert result.file == path


# ---- valid trees round-trip ----------------------------------------------------------------------------

_names = itertools.count()


def trees(depth: int = 4) -> st.SearchStrategy:
    """Random valid task trees as plain data, leaves named uniquely (depth up to 4, as the property tests draw them)."""
    leaf = st.builds(lambda: f"PickAndPlace(O{next(_names)})")
    if depth == 1:
        return leaf
    goal = st.tuples(
        st.sampled_from(["THEN", "AND", "OR"]), st.lists(trees(depth - 1), min_size=1, max_size=4)
    )
    return st.one_of(leaf, goal.map(lambda kind_children: {kind_children[0]: kind_children[1]}))


@FUZZ
@given(trees(), st.booleans())
def test_valid_trees_survive_yaml_dump_and_load(root, flow):
    text = yaml.safe_dump({"name": "fuzz", "root": root}, default_flow_style=flow, sort_keys=False)
    tree = parse_task(parse_yaml_text(text, "fuzz.yaml"), "fuzz.yaml")
    assert tree.root.structure() == root
    assert len(tree.leaves) == len(set(tree.objects))
