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
    lines += _TeamGrid(snapshots, robots, stale, PHASE_SYMBOLS_ASCII if ascii_only else PHASE_SYMBOLS).lines(colour)
    lines.append(LEGEND if not ascii_only else LEGEND.replace("✓", "v"))
    return "\n".join(lines)


class _TeamGrid:
    """The table under the robots' lines: a row per node of the first robot's tree (indented by depth,
    with its kind's symbol), a column per robot (phase mark, level, potential, owner; "-" where that
    robot's tree has no such node)."""

    def __init__(self, snapshots: Mapping[str, TreeSnapshot], robots: list[str], stale: Mapping[str, bool],
                 symbols: Mapping):
        self.snapshots, self.robots, self.stale = snapshots, robots, stale
        self.nodes = snapshots[robots[0]].tree.nodes
        self.names = [("    " * depth_of(n.id)) + f"{n.symbol} {n.label}" for n in self.nodes]
        self.phase = {robot: phases(snap) for robot, snap in snapshots.items()}
        self.cells = {robot: [self._cell(robot, node.id, symbols) for node in self.nodes] for robot in robots}

    def _cell(self, robot: str, node_id: str, symbols: Mapping) -> str:
        n = self.snapshots[robot].tree.by_id.get(node_id)
        if n is None:
            return "-"
        s = n.state
        cell = f"[{symbols[self.phase[robot][n.id]]}] {s.activation_level:7.3f} {s.activation_potential:7.3f}"
        return cell + (f"  {s.owner}" if s.owner else "")

    def lines(self, colour: bool) -> list[str]:
        robots, width = self.robots, max(len(n) for n in self.names)
        titles = {robot: robot + (" (stale)" if self.stale[robot] else "") for robot in robots}
        widths = {robot: max(len(titles[robot]), 19, *(len(c) for c in self.cells[robot])) for robot in robots}
        out = [(" " * width + "  " + "  ".join(titles[r].ljust(widths[r]) for r in robots)).rstrip(),
               (" " * width + "  " + "  ".join(("      level potential").ljust(widths[r]) for r in robots)).rstrip()]
        for i, (node, name) in enumerate(zip(self.nodes, self.names, strict=True)):
            parts = [name.ljust(width)]
            parts += [self._coloured(robot, node.id, self.cells[robot][i].ljust(widths[robot]), colour)
                      for robot in robots]
            out.append("  ".join(parts).rstrip())
        return out

    def _coloured(self, robot: str, node_id: str, cell: str, colour: bool) -> str:
        """Dimmed for a stale robot, in its phase's colour otherwise (with ``colour``)."""
        if not colour:
            return cell
        if self.stale[robot]:
            return DIM + cell + _RESET
        n = self.snapshots[robot].tree.by_id.get(node_id)
        if n is not None and _ANSI[self.phase[robot][n.id]]:
            return _ANSI[self.phase[robot][n.id]] + cell + _RESET
        return cell
