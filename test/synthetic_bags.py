"""Bags made from a scripted run, for the analysis tests: no robots needed.

:func:`scripted_states` turns a list of executions into what each robot node would publish at a fixed
rate (the same ``TreeState`` fields and meanings as ``ros/``'s publisher), and :func:`write_bag` writes
those states, plus optional gripper poses, object poses and action status, to a real ROS 1 bag with
``rosbags``. Reading such a bag back must give the executions again, to within one cycle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from rosbags.rosbag1 import Writer

from multi_robot_task_tree.analysis import msgtypes
from multi_robot_task_tree.analysis.snapshot import TreeSnapshot
from multi_robot_task_tree.analysis.timeline import Execution, done_time
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree, state_fields

START_STAMP = 1_700_000_000.0  # an absolute start time, as a wall or sim clock would give


def scripted_states(
    tree: TaskTree,
    executions: Sequence[Execution],
    robots: Sequence[str],
    rate_hz: float = 20.0,
    until: float | None = None,
    until_per_robot: Mapping[str, float] | None = None,
    threshold: float = ActivationParams.threshold,
) -> dict[str, list[TreeSnapshot]]:
    """What each robot would publish each cycle (stamps relative to 0) while the executions happen.

    A robot's view: ``running``/``active``/``owner`` for the leaf it executes; ``done`` with
    ``owner`` for leaves it finished successfully; ``peer_active``/``peer_done`` for the team; goal
    nodes done once satisfied on the team timeline. Levels and potentials are smooth made-up curves
    that differ per node, so plots have something to show.
    """
    end = until if until is not None else max((e.end or e.start for e in executions), default=0.0) + 1.0
    first_success = {}
    for e in executions:
        if e.success and e.end is not None:
            first_success[e.behavior] = min(first_success.get(e.behavior, math.inf), e.end)
    done_at = {node.id: done_time(node, first_success) for node in tree.nodes}
    leaf_of = {leaf.label: leaf for leaf in tree.leaves}
    started_at = {node.id: min((e.start for e in executions if e.behavior in {x.label for x in node.leaves()}),
                               default=math.inf) for node in tree.nodes}  # fmt: skip
    out: dict[str, list[TreeSnapshot]] = {}
    for robot in robots:
        stop = (until_per_robot or {}).get(robot, end)
        frames = []
        cycle = 0
        while cycle / rate_hz <= stop + 1e-9:
            t = cycle / rate_hz
            running_by = {
                e.behavior: e.robot for e in executions if e.start <= t and (e.end is None or t < e.end)
            }
            mine = [label for label, r in running_by.items() if r == robot]
            view = TaskTree(tree.name, _blank_copy(tree.root))  # this robot's tree at this cycle
            for node in view.nodes:
                d = done_at[node.id]
                team_done = d is not None and t >= d
                state = node.state
                eligible = not team_done and _eligible(node, t, done_at, started_at)
                wave = 0.1 * math.sin(2.0 * t + node.index)
                state.activation_level = (0.4 + wave) if eligible else max(0.0, 0.05 + 0.5 * wave)
                state.activation_potential = 1.0 / (1.0 + node.index + 0.1 * t)
                if node.is_leaf:
                    owner = running_by.get(node.label)
                    winner = next(
                        (e.robot for e in executions if e.behavior == node.label and e.success and e.end == d),
                        None,
                    )
                    if owner is None and team_done:
                        owner = winner
                    state.active = running_by.get(node.label) == robot
                    state.done = team_done and winner == robot
                    state.peer_active = node.label in running_by
                    state.peer_done = team_done
                    state.owner = owner or ""
                else:
                    under = {leaf.label for leaf in node.leaves()}
                    state.active = any(label in under for label in mine)
                    state.done = team_done
                    state.peer_active = any(label in under for label in running_by)
                    state.peer_done = team_done
            running = leaf_of[mine[0]].id if mine else ""
            frames.append(TreeSnapshot(robot, cycle, t, bool(mine), running, threshold, view))
            cycle += 1
        out[robot] = frames
    return out


def _blank_copy(node: Node) -> Node:
    """The subtree again, with fresh states (deepcopy is ten times slower)."""
    if isinstance(node, Behaviour):
        return Behaviour(node.behaviour, node.obj)
    return type(node)([_blank_copy(child) for child in node.children])


def _eligible(node: Node, t: float, done_at: Mapping[str, float | None], started_at: Mapping[str, float]) -> bool:
    """Would the node get activation at time t: the predecessors of its branch done in every goal above it
    (earlier THEN siblings), no other branch begun under a goal whose children exclude each other (OR)."""
    child = node
    for parent in child.ancestors():
        for earlier in parent.predecessors(child):
            d = done_at[earlier.id]
            if d is None or d > t:
                return False
        if parent.exclusive and any(started_at[other.id] <= t for other in parent.children if other is not child):
            return False
        child = parent
    return True


def _stamp(store, seconds: float):
    time_cls = store.types["builtin_interfaces/msg/Time"]
    sec = math.floor(seconds)
    return time_cls(sec=sec, nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def _header(store, seq: int, seconds: float, frame: str = "world"):
    return store.types["std_msgs/msg/Header"](seq=seq, stamp=_stamp(store, seconds), frame_id=frame)


def tree_state_msg(store, snap: TreeSnapshot, stamp: float, seq: int = 0):
    node_cls = store.types[msgtypes.NODE_STATE]
    nodes = [node_cls(id=n.id, label=n.label, kind=n.kind, **state_fields(n.state)) for n in snap.tree.nodes]
    return store.types[msgtypes.TREE_STATE](
        header=_header(store, seq, stamp),
        robot=snap.robot,
        cycle=snap.cycle,
        busy=snap.busy,
        running=snap.running,
        threshold=snap.threshold,
        nodes=nodes,
    )


def _pose(store, x: float, y: float, z: float):
    types = store.types
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )


def write_bag(
    path: str | Path,
    states: Mapping[str, Iterable[TreeSnapshot]],
    *,
    start: float = START_STAMP,
    gripper: Mapping[str, Iterable[tuple[float, float, float, float]]] | None = None,
    object_poses: Mapping[str, Iterable[tuple[float, Mapping[str, tuple[float, float, float]]]]] | None = None,
    status: Mapping[str, Iterable[tuple[float, str, int]]] | None = None,
    zero_stamps: bool = False,
    chunk_bytes: int | None = None,
    state_topic: str = "/{robot}/task_tree/state",
) -> Path:
    """Write a ROS 1 bag: states per robot, optional gripper (t,x,y,z), object poses per source
    ("sim"/"vision": (t, {name: (x,y,z)})) and action status (t, goal id, status code).

    Times are relative to ``start``; ``zero_stamps`` leaves header stamps at 0 (a careless publisher);
    ``chunk_bytes`` makes the writer close chunks sooner (for multi-chunk bags).
    """
    store = msgtypes.typestore()
    path = Path(path)
    writer = Writer(path)
    if chunk_bytes is not None:
        writer.chunk_threshold = chunk_bytes
    records: list[tuple[float, object, bytes]] = []  # (time, connection, data)
    with writer:
        conns: dict[str, object] = {}

        def connection(topic: str, msgtype: str):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            return conns[topic]

        for robot, frames in states.items():
            conn = connection(state_topic.format(robot=robot), msgtypes.TREE_STATE)
            for seq, snap in enumerate(frames):
                msg = tree_state_msg(store, snap, 0.0 if zero_stamps else start + snap.stamp, seq)
                records.append((snap.stamp, conn, bytes(store.serialize_ros1(msg, msgtypes.TREE_STATE))))
        for robot, samples in (gripper or {}).items():
            conn = connection(f"/{robot}/gripper_pose", msgtypes.POSE_STAMPED)
            for seq, (t, x, y, z) in enumerate(samples):
                msg = store.types[msgtypes.POSE_STAMPED](header=_header(store, seq, start + t), pose=_pose(store, x, y, z))
                records.append((t, conn, bytes(store.serialize_ros1(msg, msgtypes.POSE_STAMPED))))
        for source, samples in (object_poses or {}).items():
            conn = connection(f"/{source}/object_poses", msgtypes.OBJECT_POSES)
            for seq, (t, named) in enumerate(samples):
                msg = store.types[msgtypes.OBJECT_POSES](
                    header=_header(store, seq, start + t),
                    names=list(named),
                    poses=[_pose(store, *xyz) for xyz in named.values()],
                )
                records.append((t, conn, bytes(store.serialize_ros1(msg, msgtypes.OBJECT_POSES))))
        for robot, samples in (status or {}).items():
            conn = connection(f"/{robot}/pick_and_place/status", msgtypes.GOAL_STATUS_ARRAY)
            types = store.types
            for seq, (t, goal, code) in enumerate(samples):
                goal_status = types["actionlib_msgs/msg/GoalStatus"](
                    goal_id=types["actionlib_msgs/msg/GoalID"](stamp=_stamp(store, start + t), id=goal),
                    status=code,
                    text="",
                )
                msg = types[msgtypes.GOAL_STATUS_ARRAY](header=_header(store, seq, start + t), status_list=[goal_status])
                records.append((t, conn, bytes(store.serialize_ros1(msg, msgtypes.GOAL_STATUS_ARRAY))))
        for t, conn, data in sorted(records, key=lambda r: r[0]):
            writer.write(conn, int(round((start + t) * 1e9)), data)
    return path


def unfinished_copy(src: str | Path, dst: str | Path, keep_fraction_of_last_chunk: float = 1.0) -> Path:
    """Copy a complete bag into the shape ``rosbag record`` leaves when it is killed (``X.bag.active``).

    The recorder writes the bag header with ``index_pos=0`` and opens each chunk with placeholder sizes
    of 0, filling them in only when the chunk closes; the index comes last, at close. So: zero the
    index position, zero the last chunk's sizes, drop everything after its data, and optionally keep
    only part of that data (the recorder's buffer not yet flushed).
    """
    from multi_robot_task_tree.analysis.bagfile import MAGIC, OP_CHUNK, _op, _parse_record

    data = bytearray(Path(src).read_bytes())
    fields, _, _, pos = _parse_record(data, len(MAGIC), len(data))
    header_end = pos
    start = data.index(b"index_pos=", len(MAGIC), header_end) + len(b"index_pos=")
    data[start : start + 8] = bytes(8)
    last_chunk = None
    while pos < len(data):
        fields, dstart, dlen, after = _parse_record(data, pos, len(data))
        if _op(fields) == OP_CHUNK:
            last_chunk = (pos, dstart, after)
        pos = after
    if last_chunk is None:
        raise ValueError(f"{src}: no chunk to leave open")
    chunk_at, dstart, after = last_chunk
    size_at = data.index(b"size=", chunk_at, dstart) + len(b"size=")
    data[size_at : size_at + 4] = bytes(4)
    data[dstart - 4 : dstart] = bytes(4)  # the data length written after the record header
    keep = dstart + int((after - dstart) * keep_fraction_of_last_chunk)
    out = Path(dst)
    out.write_bytes(bytes(data[:keep]))
    return out
