"""One robot's published tree state as plain data, and the task tree rebuilt from it.

A ``TreeState`` message arrives as a rospy object (live view) or a ``rosbags`` object (bag analysis);
both have the same attribute names, so :meth:`TreeSnapshot.from_msg` takes either and the rest of the
analysis never sees ROS. Because node ids are pre-order paths and every message lists all nodes with
kind and label, the tree itself can be rebuilt from one message: no task file is needed to check a bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.tree.goals import GOAL_KINDS, node_from
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree


class NodePhase(StrEnum):
    """What a node is doing on one robot at one moment (the colours of diagrams and the live view)."""

    INACTIVE = "inactive"  # level under the threshold, nobody on it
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


@dataclass
class NodeSnapshot:
    id: str
    label: str
    kind: str  # THEN, AND, OR, ... (tree/goals.py) or BEHAVIOUR
    activation_level: float = 0.0
    activation_potential: float = 0.0
    active: bool = False
    done: bool = False
    peer_active: bool = False
    peer_done: bool = False
    owner: str = ""


@dataclass
class TreeSnapshot:
    robot: str
    cycle: int
    stamp: float  # header.stamp in seconds (0.0 when the publisher left it unset)
    busy: bool
    running: str  # id of the leaf being executed, "" when idle
    nodes: list[NodeSnapshot] = field(default_factory=list)

    @cached_property
    def by_id(self) -> dict[str, NodeSnapshot]:
        return {n.id: n for n in self.nodes}

    @classmethod
    def from_msg(cls, msg: object, where: str = "TreeState") -> TreeSnapshot:
        """Copy a rospy or rosbags ``TreeState`` into plain data; a bad kind raises InputError."""
        stamp = getattr(msg.header, "stamp", None)
        seconds = 0.0
        if stamp is not None:
            if hasattr(stamp, "to_sec"):  # rospy.Time
                seconds = float(stamp.to_sec())
            else:  # rosbags builtin_interfaces/Time: sec, nanosec
                seconds = float(stamp.sec) + float(stamp.nanosec) * 1e-9
        nodes = []
        for i, n in enumerate(msg.nodes):
            kind = str(n.kind)
            if kind not in GOAL_KINDS and kind != Behaviour.kind:
                raise InputError(
                    None, f"{where}.nodes[{i}].kind", f"unknown node kind {n.kind!r} (node {n.id!r})"
                )
            nodes.append(
                NodeSnapshot(
                    id=n.id,
                    label=n.label,
                    kind=kind,
                    activation_level=float(n.activation_level),
                    activation_potential=float(n.activation_potential),
                    active=bool(n.active),
                    done=bool(n.done),
                    peer_active=bool(n.peer_active),
                    peer_done=bool(n.peer_done),
                    owner=n.owner,
                )
            )
        return cls(msg.robot, int(msg.cycle), seconds, bool(msg.busy), msg.running, nodes)

    def structure(self) -> tuple:
        """What must be equal between two snapshots of the same tree."""
        return tuple((n.id, n.kind, n.label) for n in self.nodes)


def tree_from_snapshot(snapshot: TreeSnapshot, name: str = "task", file: str | None = None) -> TaskTree:
    """Rebuild the task tree from node ids (dotted pre-order paths), kinds and labels.

    Raises InputError when the ids do not form a tree (a missing parent, a gap among siblings, a leaf
    with children) so a bag from a broken publisher is not silently misread.
    """
    where = f"{snapshot.robot or '?'} TreeState"
    if not snapshot.nodes:
        raise InputError(file, where, "the message lists no nodes")
    built: dict[str, Node] = {}
    children: dict[str, list[tuple[int, Node]]] = {}
    for n in snapshot.nodes:
        try:
            node = node_from(n.kind, n.label)
        except ValueError as err:
            raise InputError(file, f"{where}: node {n.id}", str(err)) from None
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


def phase_of(node: NodeSnapshot, running_here: bool, threshold: float) -> NodePhase:
    """One node's phase; ``running_here``: this robot executes the node (or, for a goal, a leaf under it)."""
    if node.done or node.peer_done:
        return NodePhase.DONE
    if running_here:
        return NodePhase.RUNNING
    if node.peer_active and not node.active:
        return NodePhase.PEER
    if node.active or node.activation_level >= threshold:
        return NodePhase.ACTIVE
    return NodePhase.INACTIVE


def running_ids(snapshot: TreeSnapshot) -> set[str]:
    """Ids of the nodes this robot is executing now: the running leaf and its ancestors."""
    if not snapshot.running:
        return set()
    parts = snapshot.running.split(".")
    return {".".join(parts[: i + 1]) for i in range(len(parts))}
