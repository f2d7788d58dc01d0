"""One robot's tree as text (py_trees' console style) and as Graphviz, from a :class:`TreeSnapshot`.

Plain functions over plain data, so the live view (``scripts/watch_tree``), bag replays and tests all
render the same way. The text form marks each node with its kind's symbol, as py_trees does (``{-}``
sequence = THEN, ``/_/`` parallel = AND, ``[o]`` selector = OR, ``-->`` behaviour; each kind's class
carries its own), then its phase on this robot (judged with the threshold the robot ran with), its
activation level and potential, and the leaf's owner.
"""

from __future__ import annotations

from multi_robot_task_tree.analysis.snapshot import (
    PHASE_COLOURS,
    NodePhase,
    TreeSnapshot,
    phase_of,
    running_ids,
)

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


def phases(snapshot: TreeSnapshot) -> dict[str, NodePhase]:
    """Each node's phase on the snapshot's robot."""
    here = running_ids(snapshot)
    return {n.id: phase_of(n.state, n.id in here, snapshot.threshold) for n in snapshot.tree.nodes}


def render_text(snapshot: TreeSnapshot, ascii_only: bool = False, colour: bool = False) -> str:
    """The tree, one node a line, indented by depth, with phase, level, potential and owner."""
    symbols = PHASE_SYMBOLS_ASCII if ascii_only else PHASE_SYMBOLS
    phase = phases(snapshot)
    nodes = snapshot.tree.nodes
    state = f"running {snapshot.running}" if snapshot.running else ("busy" if snapshot.busy else "idle")
    if snapshot.running and snapshot.running in snapshot.tree.by_id:
        state += f" {snapshot.tree.by_id[snapshot.running].label}"
    lines = [f"{snapshot.robot or '?'}  cycle {snapshot.cycle}  t {snapshot.stamp:.2f}  {state}"]
    names = [("    " * depth_of(n.id)) + f"{n.symbol} {n.label}" for n in nodes]
    width = max((len(x) for x in names), default=0)
    for node, name in zip(nodes, names, strict=True):
        p = phase[node.id]
        mark = f"[{symbols[p]}]"
        line = (
            f"{name.ljust(width)}  {mark}  level {node.state.activation_level:6.3f}  "
            f"potential {node.state.activation_potential:6.3f}"
        )
        if node.state.owner:
            line += f"  owner {node.state.owner}"
        if colour and _ANSI[p]:
            line = _ANSI[p] + line + _RESET
        lines.append(line.rstrip())
    lines.append(LEGEND if not ascii_only else LEGEND.replace("✓", "v"))
    return "\n".join(lines)


def _dot_quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def render_dot(snapshot: TreeSnapshot) -> str:
    """Graphviz source: each node in its kind's shape (THEN box, AND parallelogram, OR octagon, leaves
    ellipses), filled with the colour of its phase (the timing diagram's colours)."""
    phase = phases(snapshot)
    title = f"{snapshot.robot} cycle {snapshot.cycle}"
    out = [
        f"digraph {_dot_quote('task_tree_' + (snapshot.robot or 'robot'))} {{",
        f"  label={_dot_quote(title)}; labelloc=t; fontname=Helvetica;",
        "  node [style=filled, fontname=Helvetica, fontsize=10];",
    ]
    for n in snapshot.tree.nodes:
        p = phase[n.id]
        s = n.state
        text = f"{n.label}\\n{p.value}  level {s.activation_level:.2f}  pot {s.activation_potential:.2f}"
        if s.owner:
            text += f"\\nowner {s.owner}"
        font = "white" if p in (NodePhase.DONE, NodePhase.RUNNING) else "black"
        label = '"' + text.replace('"', '\\"') + '"'
        out.append(
            f"  {_dot_quote(n.id)} [label={label}, shape={n.shape}, "
            f"fillcolor={_dot_quote(PHASE_COLOURS[p])}, fontcolor={font}];"
        )
    for n in snapshot.tree.nodes:
        if n.parent is not None:
            out.append(f"  {_dot_quote(n.parent.id)} -> {_dot_quote(n.id)};")
    out.append("}")
    return "\n".join(out) + "\n"
