"""One robot's published tree state, read back: the task tree rebuilt from a ``TreeState`` message.

A ``TreeState`` message arrives as a rospy object (live view, run monitor) or a ``rosbags`` object
(bag analysis); both have the same attribute names, so :meth:`TreeSnapshot.from_msg` takes either and the
rest of the analysis never sees ROS. Because node ids are pre-order paths and every message lists all
nodes with kind and label, the tree itself is rebuilt from the message (through the registry of goal
kinds): no task file is needed to check a bag. Each rebuilt node carries the
:class:`~multi_robot_task_tree.tree.nodes.NodeState` the robot published, the very record its own tree
holds; the message also says the activation threshold the robot ran with, so the analysis judges levels
as the robot did (:func:`phase_of` uses the algorithm's own comparison).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.activation import ActivationParams, over_threshold
from multi_robot_task_tree.tree.goals import node_from
from multi_robot_task_tree.tree.nodes import Node, NodeState, TaskTree


class NodePhase(StrEnum):
    """What a node is doing on one robot at one moment (the colours of diagrams and the live view)."""

    INACTIVE = "inactive"  # level not over the threshold, nobody on it
    ACTIVE = "active"  # level over the threshold (or taken here, not yet executing)
    PEER = "peer"  # a teammate holds it
    RUNNING = "running"  # this robot executes it (a goal: a leaf under it)
    DONE = "done"  # done by anyone on the team


PHASE_COLOURS = {
    NodePhase.INACTIVE: "#e6e6e6",
    NodePhase.ACTIVE: "#f2b134",
    NodePhase.PEER: "#9ecae1",
    NodePhase.RUNNING: "#2ca02c",
    NodePhase.DONE: "#4d4d4d",
}

# Bags recorded before TreeState carried the threshold: the robots then always ran the default.
RECORDED_BEFORE_THRESHOLD = ActivationParams.threshold


@dataclass
class TreeSnapshot:
    """One ``TreeState`` message: who sent it, when, and its tree with every node's state."""

    robot: str
    cycle: int
    stamp: float  # header.stamp in seconds (0.0 when the publisher left it unset)
    busy: bool
    running: str  # id of the leaf being executed, "" when idle
    threshold: float  # the activation threshold the robot ran with
    tree: TaskTree  # rebuilt from the message; node.state is what the robot published

    @classmethod
    def from_msg(
        cls, msg: object, where: str = "TreeState", name: str = "task", file: str | None = None
    ) -> TreeSnapshot:
        """Read a rospy or rosbags ``TreeState``; InputError when its nodes do not form a tree of known
        kinds (``where`` and ``file`` locate the message in the error)."""
        stamp = getattr(msg.header, "stamp", None)
        seconds = 0.0
        if stamp is not None:
            if hasattr(stamp, "to_sec"):  # rospy.Time
                seconds = float(stamp.to_sec())
            else:  # rosbags builtin_interfaces/Time: sec, nanosec
                seconds = float(stamp.sec) + float(stamp.nanosec) * 1e-9
        threshold = float(getattr(msg, "threshold", RECORDED_BEFORE_THRESHOLD))
        tree = tree_from_nodes(msg.nodes, name, f"{msg.robot or '?'} {where}", file)
        return cls(msg.robot, int(msg.cycle), seconds, bool(msg.busy), msg.running, threshold, tree)

    def structure(self) -> tuple:
        """What must be equal between two snapshots of the same tree."""
        return tuple((n.id, n.kind, n.label) for n in self.tree.nodes)


def tree_from_nodes(
    nodes: list, name: str = "task", where: str = "TreeState", file: str | None = None
) -> TaskTree:
    """Rebuild the task tree from ``NodeState`` messages: node ids (dotted pre-order paths), kinds, labels
    and states.

    Raises InputError when a kind is unknown or the ids do not form a tree (a missing parent, a gap among
    siblings, a leaf with children), so a bag from a broken publisher is not silently misread.
    """
    if not nodes:
        raise InputError(file, where, "the message lists no nodes")
    built: dict[str, Node] = {}
    children: dict[str, list[tuple[int, Node]]] = {}
    for n in nodes:
        try:
            node = node_from(str(n.kind), str(n.label))
        except ValueError as err:
            raise InputError(file, f"{where}: node {n.id}", str(err)) from None
        node.state = NodeState.from_fields(n)
        if n.id in built:
            raise InputError(file, f"{where}: node {n.id}", "id listed twice")
        built[n.id] = node
        if n.id != "0":
            parent_id, _, pos = n.id.rpartition(".")
            if not parent_id or not pos.isdigit():
                raise InputError(file, f"{where}: node {n.id}", "id is not a dotted path under the root '0'")
            children.setdefault(parent_id, []).append((int(pos), node))
    if "0" not in built:
        raise InputError(file, where, "no root node with id '0'")
    for parent_id, kids in children.items():
        parent = built.get(parent_id)
        if parent is None:
            raise InputError(file, f"{where}: node {parent_id}", "children listed but the node itself is missing")
        if parent.is_leaf:
            raise InputError(file, f"{where}: node {parent_id}", "a behaviour leaf cannot have children")
        kids.sort(key=lambda item: item[0])
        if [pos for pos, _ in kids] != list(range(len(kids))):
            raise InputError(file, f"{where}: node {parent_id}", "child positions are not 0..n-1")
        parent.children = [node for _, node in kids]
    for node_id, node in built.items():
        if not node.is_leaf and not node.children:
            raise InputError(file, f"{where}: node {node_id}", f"{node.kind} node without children")
    return TaskTree(name, built["0"])


def phase_of(state: NodeState, running_here: bool, threshold: float) -> NodePhase:
    """One node's phase; ``running_here``: this robot executes the node (or, for a goal, a leaf under it)."""
    if state.done or state.peer_done:
        return NodePhase.DONE
    if running_here:
        return NodePhase.RUNNING
    if state.peer_active and not state.active:
        return NodePhase.PEER
    if state.active or over_threshold(state.activation_level, threshold):
        return NodePhase.ACTIVE
    return NodePhase.INACTIVE


def running_ids(snapshot: TreeSnapshot) -> set[str]:
    """Ids of the nodes this robot is executing now: the running leaf and its ancestors."""
    if not snapshot.running:
        return set()
    parts = snapshot.running.split(".")
    return {".".join(parts[: i + 1]) for i in range(len(parts))}
