"""The whole team's trees on one screen: one row per node, one column per robot (the live view's text).

Each robot's column shows the node's phase on that robot (the same marks as ``tree_view``, judged with
the threshold that robot runs with), its activation level and potential, and the leaf's owner. A robot
whose last state is older than ``stale_after`` seconds is marked stale in its header and its column is
dimmed: after a run ends (or a robot dies) the screen says so instead of showing the last state as if
it were live.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from multi_robot_task_tree.analysis.snapshot import TreeSnapshot
from multi_robot_task_tree.analysis.tree_view import (
    _ANSI,  # the live views' one colour scheme
    _RESET,
    LEGEND,
    PHASE_SYMBOLS,
    PHASE_SYMBOLS_ASCII,
    depth_of,
    phases,
)

DIM = "\x1b[2m"
DEFAULT_STALE_S = 2.0


def robot_line(snapshot: TreeSnapshot, age: float, stale_after: float) -> str:
    """``pr2  cycle 812  t 21.02  running 0.0.2 PickAndPlace(Tea)`` (and ``STALE ...`` when it is)."""
    state = f"running {snapshot.running}" if snapshot.running else ("busy" if snapshot.busy else "idle")
    if snapshot.running and snapshot.running in snapshot.tree.by_id:
        state += f" {snapshot.tree.by_id[snapshot.running].label}"
    line = f"{snapshot.robot or '?'}  cycle {snapshot.cycle}  t {snapshot.stamp:.2f}  {state}"
    if age > stale_after:
        line += f"  STALE: no state for {age:.1f} s"
    return line


def render_team(snapshots: Mapping[str, TreeSnapshot], ages: Mapping[str, float], missing: Sequence[str] = (),
                stale_after: float = DEFAULT_STALE_S, ascii_only: bool = False, colour: bool = False) -> str:
    """Every robot's tree side by side; ``ages``: seconds since each robot's last state; ``missing``:
    robots watched that have sent nothing yet."""
    symbols = PHASE_SYMBOLS_ASCII if ascii_only else PHASE_SYMBOLS
    robots = sorted(snapshots)
    stale = {robot: ages.get(robot, 0.0) > stale_after for robot in robots}
    lines = []
    for robot in robots:
        line = robot_line(snapshots[robot], ages.get(robot, 0.0), stale_after)
        lines.append(f"{DIM}{line}{_RESET}" if colour and stale[robot] else line)
    lines += [f"{robot}  (no state yet)" for robot in missing]
    if not robots:
        return "\n".join(lines)
    if all(stale.values()):
        lines.append("no robot has published for a while: the run has ended, or the robots are gone")
    first = snapshots[robots[0]]
    for robot in robots[1:]:
        if snapshots[robot].structure() != first.structure():
            lines.append(f"note: {robot} runs another tree than {robots[0]}; rows follow {robots[0]}'s, matched by id")
    nodes = first.tree.nodes
    names = [("    " * depth_of(n.id)) + f"{n.symbol} {n.label}" for n in nodes]
    width = max(len(n) for n in names)
    phase = {robot: phases(snap) for robot, snap in snapshots.items()}
    cells: dict[str, list[str]] = {}
    for robot in robots:
        by_id = snapshots[robot].tree.by_id
        column = []
        for node in nodes:
            n = by_id.get(node.id)
            if n is None:
                column.append("-")
                continue
            s = n.state
            cell = f"[{symbols[phase[robot][n.id]]}] {s.activation_level:7.3f} {s.activation_potential:7.3f}"
            column.append(cell + (f"  {s.owner}" if s.owner else ""))
        cells[robot] = column
    titles = {robot: robot + (" (stale)" if stale[robot] else "") for robot in robots}
    widths = {robot: max(len(titles[robot]), 19, *(len(c) for c in cells[robot])) for robot in robots}
    lines.append((" " * width + "  " + "  ".join(titles[r].ljust(widths[r]) for r in robots)).rstrip())
    lines.append((" " * width + "  " + "  ".join(("      level potential").ljust(widths[r]) for r in robots)).rstrip())
    for i, (node, name) in enumerate(zip(nodes, names, strict=True)):
        parts = [name.ljust(width)]
        for robot in robots:
            cell = cells[robot][i].ljust(widths[robot])
            n = snapshots[robot].tree.by_id.get(node.id)
            if colour:
                if stale[robot]:
                    cell = DIM + cell + _RESET
                elif n is not None and _ANSI[phase[robot][n.id]]:
                    cell = _ANSI[phase[robot][n.id]] + cell + _RESET
            parts.append(cell)
        lines.append("  ".join(parts).rstrip())
    lines.append(LEGEND if not ascii_only else LEGEND.replace("✓", "v"))
    return "\n".join(lines)
