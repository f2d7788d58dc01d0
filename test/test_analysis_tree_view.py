"""Text and Graphviz rendering of one robot's tree (analysis/tree_view.py), without ROS."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from synthetic_bags import scripted_states

from multi_robot_task_tree.analysis.snapshot import PHASE_COLOURS, NodePhase
from multi_robot_task_tree.analysis.timeline import Execution
from multi_robot_task_tree.analysis.tree_view import phases, render_dot, render_text
from multi_robot_task_tree.tree.loader import load_task

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def snapshot():
    """pr2 at t = 5 s: Cup done by pr2, Sugar running on pr2, Left_Bread done and Lettuce held by baxter."""
    tree = load_task(str(ROOT / "config/tasks/tea_time.yaml"))
    runs = [
        Execution("pr2", "PickAndPlace(Cup)", "Cup", 0.5, 4.0),
        Execution("baxter", "PickAndPlace(Left_Bread)", "Left_Bread", 0.5, 4.2),
        Execution("pr2", "PickAndPlace(Sugar)", "Sugar", 4.1, 8.0),
        Execution("baxter", "PickAndPlace(Lettuce)", "Lettuce", 4.3, 8.5),
    ]
    frames = scripted_states(tree, runs, ["pr2", "baxter"], rate_hz=20.0)["pr2"]
    return next(f for f in frames if abs(f.stamp - 5.0) < 1e-9)


def line_of(text: str, label: str) -> str:
    (line,) = [x for x in text.splitlines()[1:] if f" {label} " in x + " "]
    return line


def test_phases_on_the_robot(snapshot):
    p = {snapshot.tree.by_id[i].label: ph for i, ph in phases(snapshot).items()}
    assert p["PickAndPlace(Cup)"] is NodePhase.DONE
    assert p["PickAndPlace(Sugar)"] is NodePhase.RUNNING
    assert p["PickAndPlace(Lettuce)"] is NodePhase.PEER
    assert p["PickAndPlace(Tea)"] is NodePhase.ACTIVE
    assert p["PickAndPlace(Meat)"] is NodePhase.INACTIVE
    assert p["AND 0"] is NodePhase.RUNNING  # the running leaf's ancestors run too
    assert p["THEN 0.1"] is NodePhase.PEER


def test_render_text_like_py_trees(snapshot):
    text = render_text(snapshot)
    lines = text.splitlines()
    assert lines[0].startswith("pr2  cycle 100") and "running 0.0.1.0 PickAndPlace(Sugar)" in lines[0]
    assert lines[1].startswith("/_/ AND 0 ")
    assert line_of(text, "THEN 0.0").startswith("    {-} THEN 0.0")
    assert line_of(text, "OR 0.1.1").startswith("        [o] OR 0.1.1")
    sugar = line_of(text, "PickAndPlace(Sugar)")
    assert sugar.startswith("            --> PickAndPlace(Sugar)")
    assert "[*]" in sugar and "owner pr2" in sugar
    assert re.search(r"level\s+\d\.\d{3}\s+potential\s+\d\.\d{3}", sugar)
    assert "[✓]" in line_of(text, "PickAndPlace(Cup)")
    assert "[~]" in line_of(text, "PickAndPlace(Lettuce)") and "owner baxter" in line_of(text, "PickAndPlace(Lettuce)")
    # State marks line up in one column.
    assert len({re.search(r"\[.\]  level", x).start() for x in lines[1:-1]}) == 1
    assert len(lines) == len(snapshot.tree.nodes) + 2


def test_render_text_ascii_and_colour(snapshot):
    plain = render_text(snapshot, ascii_only=True)
    assert "✓" not in plain and "[v]" in line_of(plain, "PickAndPlace(Cup)")
    coloured = render_text(snapshot, colour=True)
    assert "\x1b[" in coloured and "\x1b[" not in render_text(snapshot)


def test_render_dot(snapshot):
    dot = render_dot(snapshot)
    assert dot.startswith('digraph "task_tree_pr2" {') and dot.rstrip().endswith("}")
    node_lines = [x for x in dot.splitlines() if "[label=" in x]
    edge_lines = [x for x in dot.splitlines() if "->" in x]
    assert len(node_lines) == len(snapshot.tree.nodes) and len(edge_lines) == len(snapshot.tree.nodes) - 1
    sugar = next(x for x in node_lines if "PickAndPlace(Sugar)" in x)
    assert f'fillcolor="{PHASE_COLOURS[NodePhase.RUNNING]}"' in sugar and "shape=ellipse" in sugar
    assert "shape=octagon" in next(x for x in node_lines if "OR 0.1.1" in x)
    assert '"0.1.1" -> "0.1.1.1";' in edge_lines[-2] or '"0.1.1" -> "0.1.1.1";' in dot
    assert dot.count("{") == dot.count("}")
