"""Bag reading (analysis/bag.py, bagfile.py, snapshot.py, msgtypes.py) on synthetic bags.

The bags are real ROS 1 bags written with ``rosbags`` from scripted runs; reading one back must give
the scripted executions again (to within one publishing cycle), whatever happened to the file.
"""

from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace

import pytest
from synthetic_bags import START_STAMP, scripted_events, scripted_states, unfinished_copy, write_bag

from multi_robot_task_tree.analysis import msgtypes
from multi_robot_task_tree.analysis.bag import NodePhase, read_bag
from multi_robot_task_tree.analysis.bagfile import open_bag
from multi_robot_task_tree.analysis.snapshot import TreeSnapshot, tree_from_nodes
from multi_robot_task_tree.analysis.timeline import Execution, paper_table
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.robot.events import Event, EventKind
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.loader import load_task
from multi_robot_task_tree.tree.nodes import STATE_FIELDS, NodeState, state_fields

ROOT = Path(__file__).resolve().parents[1]
RATE = 20.0
CYCLE = 1.0 / RATE


@pytest.fixture(scope="module")
def tea_time():
    return load_task(str(ROOT / "config/tasks/tea_time.yaml"))


def ex(robot, obj, start, end, success=True):
    return Execution(robot, f"PickAndPlace({obj})", obj, start, end,
                     ("running" if end is None else "done") if success else "failed")


CLEAN = [
    ex("pr2", "Cup", 0.52, 4.01),
    ex("baxter", "Left_Bread", 0.52, 4.23),
    ex("pr2", "Sugar", 4.12, 8.0),
    ex("baxter", "Lettuce", 4.33, 8.5),
    ex("pr2", "Tea", 8.1, 12.0),
    ex("baxter", "Right_Bread", 8.6, 12.5),
]


def assert_same_executions(got: list[Execution], want: list[Execution]):
    """Same robots, leaves, outcomes; times within one cycle (the bag samples at the cycle rate)."""
    key = lambda e: (e.robot, e.behavior, round(e.start, 1))  # noqa: E731
    got, want = sorted(got, key=key), sorted(want, key=key)
    assert [(e.robot, e.behavior, e.success) for e in got] == [(e.robot, e.behavior, e.success) for e in want]
    for g, w in zip(got, want, strict=True):
        assert abs(g.start - w.start) <= CYCLE + 1e-6, (g, w)
        if w.end is None:
            assert g.end is None, (g, w)
        else:
            assert g.end is not None and abs(g.end - w.end) <= CYCLE + 1e-6, (g, w)


def clean_bag(tree, path, events=True, **kwargs):
    states = scripted_states(tree, CLEAN, ["pr2", "baxter"], rate_hz=RATE)
    return write_bag(
        path,
        states,
        events=scripted_events(tree, CLEAN, ["pr2", "baxter"]) if events else (),
        gripper={"pr2": [(0.0, -0.45, -0.2, 0.9), (1.0, -0.3, -0.1, 0.8)], "baxter": [(0.0, 0.45, 0.2, 0.9)]},
        object_poses={
            "sim": [(0.0, {"Cup": (0.1, 0.2, 0.65), "Tea": (0.2, 0.2, 0.65)})],
            "vision": [(0.5, {"Cup": (0.11, 0.19, 0.66)})],
        },
        status={"pr2": [(0.52, "pr2-1", 1), (4.01, "pr2-1", 3)], "baxter": [(0.52, "baxter-1", 1)]},
        **kwargs,
    ), states


@pytest.mark.slow
def test_clean_two_robot_run(tea_time, tmp_path):
    path, states = clean_bag(tea_time, tmp_path / "clean.bag")
    run = read_bag(path)
    assert run.robots == ["baxter", "pr2"]
    assert not run.truncated and run.warnings == []
    assert_same_executions(run.executions, CLEAN)
    assert run.violations() == []
    assert run.completed and abs(run.completed_at - 12.5) <= CYCLE + 1e-6
    assert abs(run.makespan - 12.5) <= CYCLE + 1e-6
    assert run.state_messages == {"pr2": len(states["pr2"]), "baxter": len(states["baxter"])}
    # The tree rebuilt from the messages is the task's tree.
    assert run.tree.root.structure() == tea_time.root.structure()
    assert paper_table(run.executions).splitlines() == [
        "1 | baxter:Left_Bread, pr2:Cup",
        "2 | baxter:Lettuce, pr2:Sugar",
        "3 | baxter:Right_Bread, pr2:Tea",
    ]
    # Side channels came through with relative times.
    assert run.gripper["pr2"] == [
        pytest.approx((0.0, -0.45, -0.2, 0.9)),
        pytest.approx((1.0, -0.3, -0.1, 0.8)),
    ]
    assert run.object_poses["vision"]["Cup"] == [pytest.approx((0.5, 0.11, 0.19, 0.66))]
    assert set(run.object_poses["sim"]) == {"Cup", "Tea"}
    assert run.action_status["pr2"] == [(pytest.approx(0.52), "pr2-1", 1), (pytest.approx(4.01), "pr2-1", 3)]
    data = run.to_json()
    assert set(data) >= {"executions", "makespan", "violations", "completed", "state_messages"}
    assert data["executions"][0].keys() == {"robot", "behavior", "object", "start", "end"}


def test_the_executions_are_the_robots_own_events_and_the_conversation_is_kept(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "clean.bag")
    run = read_bag(path)
    # from the events exactly, not within a cycle: the robots said when they started and ended
    assert sorted((e.robot, e.behavior, round(e.start, 6), round(e.end, 6)) for e in run.executions) == sorted(
        (e.robot, e.behavior, e.start, e.end) for e in CLEAN)
    kinds = [e.kind.value for e in run.events]
    assert kinds.count("claim") == kinds.count("start") == len(CLEAN) and kinds.count("grant") == len(CLEAN)
    assert run.events[0].time == 0.0 and kinds[:2] == ["begin", "begin"] and kinds[-1] == "end"
    grant = next(e for e in run.events if e.kind.value == "grant")
    assert grant.peer != grant.robot and grant.label.startswith("PickAndPlace(")


def test_a_step_whose_start_died_with_its_robot_is_read_from_the_sims_record(tea_time, tmp_path):
    """The PR2 killed as its arm began the Tea: no START of it on the events topic; the sim's arm finished
    it, the Baxter found it done in the world; /sim/object_holders saw the PR2's arm at it."""
    states = scripted_states(tea_time, CLEAN, ["pr2", "baxter"], rate_hz=RATE)
    tea = next(leaf for leaf in tea_time.leaves if leaf.label == "PickAndPlace(Tea)")
    events = [e for e in scripted_events(tea_time, CLEAN, ["pr2", "baxter"]) if e.node != tea.id]
    events.append(Event(12.6, "baxter", EventKind.WORLD_DONE, node=tea.id, label=tea.label, reason="at its place"))
    store = msgtypes.typestore()
    holders = store.types[msgtypes.OBJECT_HOLDERS]
    header = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]

    def picking(t, pairs):
        stamp = START_STAMP + t
        msg = holders(header=header(seq=0, stamp=time_cls(sec=int(stamp), nanosec=int(round(stamp % 1 * 1e9))),
                                    frame_id="world"),
                      objects=[], robots=[], picked_objects=list(pairs), picking_robots=list(pairs.values()))
        return (t, "/sim/object_holders", msgtypes.OBJECT_HOLDERS, msg)

    path = write_bag(tmp_path / "cut.bag", states, events=sorted(events, key=lambda e: e.time),
                     messages=[picking(8.0, {}), picking(8.1, {"Tea": "pr2"}), picking(12.05, {})])
    run = read_bag(path)
    (tea_run,) = [e for e in run.executions if e.behavior == tea.label]
    assert (tea_run.robot, tea_run.outcome) == ("pr2", "done")
    assert tea_run.start == pytest.approx(8.1) and tea_run.end == pytest.approx(12.05)
    assert run.violations() == [] and len(run.executions) == len(CLEAN)
    # the same bag without the sim's record: the leaf has no execution, and the run says so
    bare = read_bag(write_bag(tmp_path / "bare.bag", states, events=sorted(events, key=lambda e: e.time)))
    assert [e for e in bare.executions if e.behavior == tea.label] == []
    assert any("PickAndPlace(Tea) never ran successfully" in v for v in bare.violations())


def test_a_bag_without_events_is_read_from_its_tree_states_and_says_so(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "old.bag", events=False)
    run = read_bag(path)
    assert run.events == []
    assert any("no /<robot>/task_tree/events" in w for w in run.warnings), run.warnings
    assert_same_executions(run.executions, CLEAN)


def test_node_timelines_follow_the_run(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "clean.bag")
    run = read_bag(path)
    cup = tea_time.by_label["PickAndPlace(Cup)"].id
    pr2, baxter = run.timelines["pr2"][cup], run.timelines["baxter"][cup]
    phase_at = lambda line, t: line.phases[min(range(len(line.times)), key=lambda i: abs(line.times[i] - t))]  # noqa: E731
    assert phase_at(pr2, 2.0) is NodePhase.RUNNING
    assert phase_at(baxter, 2.0) is NodePhase.PEER
    assert phase_at(pr2, 6.0) is NodePhase.DONE and phase_at(baxter, 6.0) is NodePhase.DONE
    assert phase_at(pr2, 0.0) is NodePhase.ACTIVE  # level over the threshold before it starts
    meat = run.timelines["pr2"][tea_time.by_label["PickAndPlace(Meat)"].id]
    assert phase_at(meat, 10.0) is NodePhase.INACTIVE  # the OR's other branch was taken
    segments = pr2.segments()
    assert [s[2] for s in segments] == [NodePhase.ACTIVE, NodePhase.RUNNING, NodePhase.DONE]
    assert segments[-1][1] == pytest.approx(run.duration)
    assert len(pr2.levels) == len(pr2.potentials) == len(pr2.times) == run.state_messages["pr2"]


def test_one_robot_only(tea_time, tmp_path):
    runs = [e for e in CLEAN if e.robot == "pr2"]
    states = scripted_states(tea_time, runs, ["pr2"], rate_hz=RATE)
    run = read_bag(write_bag(tmp_path / "solo.bag", {"pr2": states["pr2"]}))
    assert run.robots == ["pr2"]
    assert_same_executions(run.executions, runs)
    assert not run.completed
    assert run.violations() == []  # not completed: judged on what it did
    assert any("topics not recorded" in w and "/pr2/gripper_pose" in w for w in run.warnings)


@pytest.mark.slow
def test_failed_attempt_and_violation_come_out_of_the_bag(tea_time, tmp_path):
    runs = [
        ex("pr2", "Cup", 0.5, 2.0, success=False),
        ex("baxter", "Cup", 2.5, 5.0),
        ex("pr2", "Left_Bread", 2.0, 4.0),
        ex("baxter", "Meat", 5.0, 7.0),
        ex("pr2", "Lettuce", 4.0, 6.0),  # the OR's second branch, at once with Meat
    ]
    states = scripted_states(tea_time, runs, ["pr2", "baxter"], rate_hz=RATE)
    run = read_bag(write_bag(tmp_path / "bad.bag", states))
    assert_same_executions(run.executions, runs)
    got = {(e.robot, e.behavior): e for e in run.executions}
    assert got[("pr2", "PickAndPlace(Cup)")].success is False
    assert got[("baxter", "PickAndPlace(Cup)")].success is True
    violations = run.violations()
    assert any("OR 0.1.1 ran 2 child subtrees" in v for v in violations), violations
    assert len(violations) == 1, violations


@pytest.mark.slow
def test_active_leaves_used_when_running_is_never_filled(tea_time, tmp_path):
    states = scripted_states(tea_time, CLEAN, ["pr2", "baxter"], rate_hz=RATE)
    for frames in states.values():
        for snap in frames:
            snap.running = ""
    run = read_bag(write_bag(tmp_path / "norunning.bag", states))
    assert_same_executions(run.executions, CLEAN)


@pytest.mark.slow
def test_zero_stamps_fall_back_to_record_time(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "zero.bag", zero_stamps=True)
    run = read_bag(path)
    assert any("stamps are zero" in w for w in run.warnings)
    assert_same_executions(run.executions, CLEAN)


def test_cut_bag_is_read_as_far_as_it_goes(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "full.bag", chunk_bytes=64 * 1024)
    full = read_bag(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.55)])
    run = read_bag(cut)
    assert run.truncated
    assert any("no usable index" in w for w in run.warnings)
    assert any("incomplete" in w and "ends inside" in w for w in run.warnings)
    assert 0.3 * full.duration < run.duration < 0.75 * full.duration
    # Every execution that ended before the cut is there as it was.
    ended = [e for e in full.executions if e.end is not None and e.end < run.duration - CYCLE]
    assert ended and all(e in run.executions for e in ended)
    assert not run.completed
    assert any(e.end is None for e in run.executions)  # work under way at the cut


@pytest.mark.slow
def test_recorder_killed_bag_active(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "rec.bag", chunk_bytes=64 * 1024)
    full = read_bag(path)
    active = unfinished_copy(path, tmp_path / "rec.bag.active", keep_fraction_of_last_chunk=0.5)
    run = read_bag(active)
    assert run.truncated and run.name == "rec"
    assert any("never closed" in w for w in run.warnings), run.warnings
    assert run.robots == ["baxter", "pr2"]
    assert 0 < sum(run.state_messages.values()) < sum(full.state_messages.values())
    ended = [e for e in full.executions if e.end is not None and e.end < run.duration - CYCLE]
    assert ended and all(e in run.executions for e in ended)


@pytest.mark.slow
def test_recorder_killed_with_everything_flushed_reads_all(tea_time, tmp_path):
    path, _ = clean_bag(tea_time, tmp_path / "rec.bag")
    full = read_bag(path)
    run = read_bag(unfinished_copy(path, tmp_path / "rec.bag.active"))
    assert run.truncated
    assert run.state_messages == full.state_messages
    assert run.executions == full.executions


@pytest.mark.slow
@pytest.mark.parametrize("compression", ["bz2", "lz4"])
def test_compressed_cut_bag(tea_time, tmp_path, compression):
    from rosbags.rosbag1 import Writer

    path = tmp_path / f"{compression}.bag"
    states = scripted_states(tea_time, CLEAN, ["pr2", "baxter"], rate_hz=RATE)
    store = msgtypes.typestore()
    from synthetic_bags import START_STAMP, tree_state_msg

    writer = Writer(path)
    writer.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    writer.chunk_threshold = 64 * 1024
    with writer:
        conns = {r: writer.add_connection(f"/{r}/task_tree/state", msgtypes.TREE_STATE, typestore=store) for r in states}
        frames = sorted(((s.stamp, r, s) for r, fs in states.items() for s in fs), key=lambda x: x[0])
        for seq, (t, robot, snap) in enumerate(frames):
            msg = tree_state_msg(store, snap, START_STAMP + t, seq)
            writer.write(conns[robot], int((START_STAMP + t) * 1e9), store.serialize_ros1(msg, msgtypes.TREE_STATE))
    full = read_bag(path)
    assert_same_executions(full.executions, CLEAN)
    data = path.read_bytes()
    cut = tmp_path / f"{compression}_cut.bag"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    run = read_bag(cut)
    assert run.truncated and 0 < sum(run.state_messages.values()) < sum(full.state_messages.values())


def test_bag_without_tree_states_lists_what_it_has(tmp_path):
    path = write_bag(tmp_path / "poses.bag", {}, gripper={"pr2": [(0.0, 1.0, 2.0, 3.0)]})
    with pytest.raises(InputError) as info:
        read_bag(path)
    text = str(info.value)
    assert text.startswith(str(path))
    assert "no /<robot>/task_tree/state topic" in text
    assert "/pr2/gripper_pose (geometry_msgs/msg/PoseStamped, 1 messages)" in text


def test_empty_bag_lists_no_topics(tmp_path):
    path = write_bag(tmp_path / "empty.bag", {})
    with pytest.raises(InputError, match="no topics at all"):
        read_bag(path)


@pytest.mark.parametrize(
    "content, reason",
    [
        (b"hello, I am a text file\n", "not a ROS 1 bag"),
        (b"", "empty file"),
        (b"#ROSBAG V1.2\n" + b"\0" * 100, "unsupported bag version"),
    ],
)
def test_not_a_bag(tmp_path, content, reason):
    path = tmp_path / "x.bag"
    path.write_bytes(content)
    with pytest.raises(InputError, match=reason) as info:
        read_bag(path)
    assert info.value.file == str(path)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_bag(tmp_path / "nope.bag")
    with pytest.raises(InputError, match="is a directory"):
        read_bag(tmp_path)


def test_garbage_after_the_magic_is_reported_not_raised(tmp_path):
    path = tmp_path / "garbage.bag"
    path.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 20)
    bag = open_bag(path)  # no usable index, records unreadable: an empty, flagged bag
    assert bag.truncated and bag.messages == []
    with pytest.raises(InputError, match="no /<robot>/task_tree/state topic"):
        read_bag(path)


def test_robots_with_different_trees_are_refused(tea_time, tmp_path):
    sandwich = load_task(str(ROOT / "config/tasks/sandwich.yaml"))
    a = scripted_states(tea_time, [], ["pr2"], until=1.0)
    b = scripted_states(sandwich, [], ["baxter"], until=1.0)
    with pytest.raises(InputError, match="different tasks"):
        read_bag(write_bag(tmp_path / "mixed.bag", {**a, **b}))


def node_msgs(tree) -> list[SimpleNamespace]:
    """The ``nodes`` of a TreeState message for ``tree``, as plain objects (rospy and rosbags alike)."""
    return [SimpleNamespace(id=n.id, label=n.label, kind=n.kind, **state_fields(n.state)) for n in tree.nodes]


def test_tree_from_nodes_round_trip_and_errors(tea_time):
    tea_time = copy.deepcopy(tea_time)  # the fixture is shared: give one leaf a state of its own
    tea_time.by_label["PickAndPlace(Tea)"].state = NodeState(0.25, 0.5, True, False, True, False, "pr2")
    rebuilt = tree_from_nodes(node_msgs(tea_time), name=tea_time.name)
    assert rebuilt.digest() == tea_time.digest()
    assert [(n.id, n.state) for n in rebuilt.nodes] == [(n.id, n.state) for n in tea_time.nodes]

    def broken(drop: str) -> list:
        return [n for n in node_msgs(tea_time) if n.id != drop]

    with pytest.raises(InputError, match="child positions are not 0..n-1"):
        tree_from_nodes(broken("0.0.1.0"))  # Tea left alone at position 1
    with pytest.raises(InputError, match="node 0.0.1: children listed but the node itself is missing"):
        tree_from_nodes(broken("0.0.1"))
    with pytest.raises(InputError, match="no root"):
        tree_from_nodes(broken("0"))
    bad = node_msgs(tea_time)
    bad[2].label = "Cup"
    with pytest.raises(InputError, match="not of the form Behaviour"):
        tree_from_nodes(bad)
    bad = node_msgs(tea_time)
    bad[1].kind = "SEQUENCE"
    with pytest.raises(InputError, match="node 0.0: unknown node kind 'SEQUENCE'"):
        tree_from_nodes(bad)


def test_snapshot_threshold_comes_from_the_message(tea_time):
    header = SimpleNamespace(stamp=SimpleNamespace(sec=3, nanosec=500_000_000))
    msg = SimpleNamespace(header=header, robot="pr2", cycle=7, busy=False, running="", threshold=0.3,
                          nodes=node_msgs(tea_time))
    snap = TreeSnapshot.from_msg(msg)
    assert (snap.threshold, snap.stamp, snap.cycle) == (0.3, 3.5, 7)
    del msg.threshold  # a bag recorded before TreeState carried it: the robots ran the default then
    assert TreeSnapshot.from_msg(msg).threshold == ActivationParams().threshold


def test_message_fields_are_the_node_state_fields():
    """The NodeState message is id, label, kind, then tree/nodes.py's NodeState field for field."""
    fields = [line.split()[1] for line in msgtypes.EMBEDDED_MSGS["NodeState"].splitlines() if line.strip()]
    assert fields == ["id", "label", "kind", *STATE_FIELDS]


def test_embedded_message_copy_matches_the_msg_files():
    assert msgtypes.msg_dir() == ROOT / "msg"
    assert msgtypes.our_types(msgtypes.EMBEDDED_MSGS) == msgtypes.our_types()


def test_our_md5sums_match_the_generated_ros_messages():
    from multi_robot_task_tree import msg as generated

    store = msgtypes.typestore()
    for name in msgtypes.MESSAGE_NAMES:
        assert store.generate_msgdef(f"{msgtypes.PACKAGE}/msg/{name}")[1] == getattr(generated, name)._md5sum, name


@pytest.mark.slow
def test_embedded_copy_used_without_msg_folder(tea_time, tmp_path, monkeypatch):
    path, _ = clean_bag(tea_time, tmp_path / "clean.bag")
    monkeypatch.setattr(msgtypes, "msg_dir", lambda: None)
    msgtypes.typestore.cache_clear()
    try:
        assert msgtypes.message_texts() == msgtypes.EMBEDDED_MSGS
        assert_same_executions(read_bag(path).executions, CLEAN)
    finally:
        msgtypes.typestore.cache_clear()
