"""One robot's tree as text (py_trees' console style) and as Graphviz, from a :class:`TreeSnapshot`.

Plain functions over plain data, so the live view (``scripts/watch_tree``), bag replays and tests all
render the same way. The text form marks each node's kind as py_trees does (``{-}`` sequence = THEN,
``/_/`` parallel = AND, ``[o]`` selector = OR, ``-->`` behaviour), then its phase on this robot, its
activation level and potential, and the leaf's owner.
"""

from __future__ import annotations

from multi_robot_task_tree.analysis.snapshot import (
    PHASE_COLOURS,
    NodePhase,
    NodeSnapshot,
    TreeSnapshot,
    phase_of,
    running_ids,
)
from multi_robot_task_tree.tree.goals import GOAL_KINDS
from multi_robot_task_tree.tree.nodes import Behaviour, Node

DEFAULT_THRESHOLD = 0.1



def _kind(kind: str) -> type[Node]:
    return Behaviour if kind == Behaviour.kind else GOAL_KINDS[kind]


PHASE_SYMBOLS = {
    NodePhase.DONE: "✓",
    NodePhase.RUNNING: "*",
    NodePhase.ACTIVE: "+",
    NodePhase.PEER: "~",
    NodePhase.INACTIVE: " ",
}
PHASE_SYMBOLS_ASCII = {**PHASE_SYMBOLS, NodePhase.DONE: "v"}
LEGEND = "[✓] done  [*] running here  [+] active  [~] held by a teammate  [ ] inactive"

# ANSI colours for a terminal, by phase (green done, yellow running, cyan active, blue teammate).
_ANSI = {
    NodePhase.DONE: "\x1b[32m",
    NodePhase.RUNNING: "\x1b[33;1m",
    NodePhase.ACTIVE: "\x1b[36m",
    NodePhase.PEER: "\x1b[34m",
    NodePhase.INACTIVE: "",
}
_RESET = "\x1b[0m"


def depth_of(node_id: str) -> int:
    return node_id.count(".")


def phases(snapshot: TreeSnapshot, threshold: float = DEFAULT_THRESHOLD) -> dict[str, NodePhase]:
    """Each node's phase on the snapshot's robot."""
    here = running_ids(snapshot)
    return {n.id: phase_of(n, n.id in here, threshold) for n in snapshot.nodes}


def _name(node: NodeSnapshot) -> str:
    return node.label if node.kind == Behaviour.kind else f"{node.kind} {node.id}"


def render_text(
    snapshot: TreeSnapshot,
    threshold: float = DEFAULT_THRESHOLD,
    ascii_only: bool = False,
    colour: bool = False,
) -> str:
    """The tree, one node a line, indented by depth, with phase, level, potential and owner."""
    symbols = PHASE_SYMBOLS_ASCII if ascii_only else PHASE_SYMBOLS
    phase = phases(snapshot, threshold)
    state = f"running {snapshot.running}" if snapshot.running else ("busy" if snapshot.busy else "idle")
    if snapshot.running and snapshot.running in snapshot.by_id:
        state += f" {snapshot.by_id[snapshot.running].label}"
    lines = [f"{snapshot.robot or '?'}  cycle {snapshot.cycle}  t {snapshot.stamp:.2f}  {state}"]
    names = [("    " * depth_of(n.id)) + f"{_kind(n.kind).symbol} {_name(n)}" for n in snapshot.nodes]
    width = max((len(x) for x in names), default=0)
    for node, name in zip(snapshot.nodes, names, strict=True):
        p = phase[node.id]
        mark = f"[{symbols[p]}]"
        line = (
            f"{name.ljust(width)}  {mark}  level {node.activation_level:6.3f}  "
            f"potential {node.activation_potential:6.3f}"
        )
        if node.owner:
            line += f"  owner {node.owner}"
        if colour and _ANSI[p]:
            line = _ANSI[p] + line + _RESET
        lines.append(line.rstrip())
    lines.append(LEGEND if not ascii_only else LEGEND.replace("✓", "v"))
    return "\n".join(lines)


def _dot_quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def render_dot(snapshot: TreeSnapshot, threshold: float = DEFAULT_THRESHOLD) -> str:
    """Graphviz source: goal nodes by shape (THEN box, AND parallelogram, OR octagon), leaves as
    ellipses, each filled with the colour of its phase (the timing diagram's colours)."""
    phase = phases(snapshot, threshold)
    title = f"{snapshot.robot} cycle {snapshot.cycle}"
    out = [
        f"digraph {_dot_quote('task_tree_' + (snapshot.robot or 'robot'))} {{",
        f"  label={_dot_quote(title)}; labelloc=t; fontname=Helvetica;",
        "  node [style=filled, fontname=Helvetica, fontsize=10];",
    ]
    for n in snapshot.nodes:
        p = phase[n.id]
        text = f"{_name(n)}\\n{p.value}  level {n.activation_level:.2f}  pot {n.activation_potential:.2f}"
        if n.owner:
            text += f"\\nowner {n.owner}"
        font = "white" if p in (NodePhase.DONE, NodePhase.RUNNING) else "black"
        label = '"' + text.replace('"', '\\"') + '"'
        out.append(
            f"  {_dot_quote(n.id)} [label={label}, shape={_kind(n.kind).shape}, "
            f"fillcolor={_dot_quote(PHASE_COLOURS[p])}, fontcolor={font}];"
        )
    for n in snapshot.nodes:
        if n.id != "0":
            parent = n.id.rpartition(".")[0]
            out.append(f"  {_dot_quote(parent)} -> {_dot_quote(n.id)};")
    out.append("}")
    return "\n".join(out) + "\n"
