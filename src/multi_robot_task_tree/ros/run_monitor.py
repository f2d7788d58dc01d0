"""The run monitor: watches every robot's events and tree state and ends the launch when the task is done.

When every robot still in the run reports the root done and nobody is busy (or ``~timeout`` passes),
it prints the execution table, built from the robots' events, and writes the run's JSON (the same
document as ``run_experiment``). A completed run
then ends the launch the way Ctrl-C does (SIGINT to the roslaunch that started this node), so a success
ends quietly; an unfinished run makes the monitor exit with status 1, and since it is ``required``,
roslaunch reports that and brings the rest of the system down.

Parameters (private):
    ~task       task file (for the tree and its name)        required
    ~scenario   scenario file (its name and its team)        required
    ~robots     robot names, comma-separated                 default: the scenario's team
    ~json       where to write the run ("" = nowhere)        default ""
    ~timeout    wall seconds before giving up                default 300
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
import xmlrpc.client
from pathlib import Path

import rospy

from ..analysis.executions import arm_motions, executions_from_events
from ..analysis.snapshot import TreeSnapshot
from ..analysis.timeline import check_executions, execution_table, executions_from_dicts, makespan_of
from ..defaults import RUN
from ..errors import InputError
from ..msg import ObjectHolders, ObjectPoses, TaskEvent, TreeState
from ..robot.events import Event, EventKind
from ..scenario import load_scenario
from ..tree.loader import load_task
from .cli import init_node, start_node
from .team import TREE_EVENTS, TREE_STATE, robot_topic

PROG = "run_monitor"
# After asking roslaunch to shut down, how long to wait for it to stop this node.
STOP_WAIT_S = 30.0


class RunMonitor:
    """What the robots said, gathered: their events (for the executions) and their tree states (done?).

    Executions come from the robots' own events (``/<robot>/task_tree/events``), derived as everywhere
    else (:func:`~multi_robot_task_tree.analysis.executions.executions_from_events`); time 0 is the
    team's earliest BEGIN. The tree states say when the task is done. A robot whose node is gone (its
    publishers vanished from the monitor's subscriptions after having been there: on one machine, the
    process died) gets an END on its behalf, so a step it had under way is interrupted, not running.
    The sim's ``/sim/object_holders`` say whose arm was at work on which object: the witness for a
    step whose robot died before its START left the process.
    """

    def __init__(self, robots: list[str] | None, task_file: str, scenario_file: str):
        self.tree = load_task(task_file)
        self.scenario = load_scenario(scenario_file)
        self.robots = robots or self.scenario.robot_names
        self._lock = threading.Lock()
        self.events: list[Event] = []
        self.bad_events = 0
        self.latest: dict[str, TreeSnapshot] = {}
        self.final_poses: dict[str, tuple[float, float, float]] = {}
        self.picking: list[tuple[float, dict[str, str]]] = []  # (sim time, {object: robot}), on change
        self._seen_publisher: set[str] = set()
        self.gone: set[str] = set()  # robots whose node is gone
        self._subs = [rospy.Subscriber(robot_topic(r, TREE_STATE), TreeState, self._on_state, callback_args=r,
                                       queue_size=100) for r in self.robots]
        self._event_subs = {r: rospy.Subscriber(robot_topic(r, TREE_EVENTS), TaskEvent, self._on_event,
                                                callback_args=r, queue_size=1000) for r in self.robots}
        self._pose_sub = rospy.Subscriber("/sim/object_poses", ObjectPoses, self._on_poses, queue_size=1)
        self._holder_sub = rospy.Subscriber("/sim/object_holders", ObjectHolders, self._on_holders, queue_size=100)

    def _on_state(self, msg: TreeState, robot: str) -> None:
        snapshot = TreeSnapshot.from_msg(msg)
        with self._lock:
            self.latest[robot] = snapshot

    def _on_event(self, msg: TaskEvent, robot: str) -> None:
        try:
            event = Event.from_message(msg, path=robot_topic(robot, TREE_EVENTS))
        except InputError as err:
            with self._lock:
                self.bad_events += 1
            rospy.logwarn_throttle(5.0, f"{PROG}: /{robot}/task_tree/events: {err}; ignored")
            return
        with self._lock:
            self.events.append(event)

    def _on_poses(self, msg: ObjectPoses) -> None:
        with self._lock:
            for name, pose in zip(msg.names, msg.poses, strict=False):
                self.final_poses[name] = (pose.position.x, pose.position.y, pose.position.z)

    def _on_holders(self, msg: ObjectHolders) -> None:
        picking = dict(zip(msg.picked_objects, msg.picking_robots, strict=False))
        with self._lock:
            if not self.picking or self.picking[-1][1] != picking:
                self.picking.append((msg.header.stamp.to_sec(), picking))

    def _check_nodes(self) -> None:
        """Note robots whose event publisher was there and is gone (the node died or ended)."""
        for robot, sub in self._event_subs.items():
            if sub.get_num_connections() > 0:
                self._seen_publisher.add(robot)
            elif robot in self._seen_publisher and robot not in self.gone:
                self.gone.add(robot)
                with self._lock:
                    self.events.append(Event(rospy.get_time(), robot, EventKind.END, reason="node gone"))

    def _left(self, robot: str) -> bool:
        """The robot is out of the run: its node is gone, it ended, or a teammate presumes it gone."""
        if robot in self.gone:
            return True
        state: dict[str, bool] = {}
        for event in self.events:
            if event.robot == robot and event.kind is EventKind.END:
                return True
            if event.kind is EventKind.PEER_GONE and event.peer == robot:
                state[event.robot] = True
            elif event.kind is EventKind.PEER_BACK and event.peer == robot:
                state[event.robot] = False
        return any(state.values())

    def complete(self) -> bool:
        """Every robot still in the run reports the task done and is idle (and at least one does)."""
        self._check_nodes()
        with self._lock:
            live = [r for r in self.robots if not self._left(r)]
            done = [r for r in live if r in self.latest and self.latest[r].tree.root.state.peer_done
                    and not self.latest[r].busy]
            return bool(done) and len(done) == len(live)

    def report(self, completed: bool) -> dict:
        with self._lock:
            records = executions_from_events(self.events, motions=arm_motions(self.picking))
            poses = dict(self.final_poses)
        return {
            "task": self.tree.name,
            "scenario": self.scenario.name,
            "robots": self.robots,
            "executions": [e.to_dict() for e in records],
            "makespan": round(makespan_of(records), 3),
            "completed": completed,
            "violations": check_executions(self.tree, records, completed=completed),
            "final_object_positions": {k: list(v) for k, v in sorted(poses.items())},
        }


def end_launch() -> bool:
    """Ask the roslaunch that started this node to shut down, as Ctrl-C would; False if there is none.

    The roslaunch is found through its own API: each roslaunch registers its XML-RPC server under
    ``/roslaunch/uris`` on the master, and answers ``get_pid``; ours is the one that is this process's
    parent (roslaunch starts its local nodes itself).
    """
    try:
        uris = rospy.get_param("/roslaunch/uris", {})
    except (KeyError, OSError, rospy.ROSException):
        return False
    for uri in uris.values():
        try:
            code, _, pid = xmlrpc.client.ServerProxy(uri).get_pid()
        except (OSError, xmlrpc.client.Error):
            continue
        if code == 1 and pid == os.getppid():
            os.kill(pid, signal.SIGINT)
            return True
    return False


def main(argv: list[str] | None = None) -> int:
    start_node(PROG, __doc__, argv)
    init_node("run_monitor")
    try:
        robots = [r.strip() for r in str(rospy.get_param("~robots", "")).split(",") if r.strip()]
        task_file, scenario_file = rospy.get_param("~task"), rospy.get_param("~scenario")
        timeout = float(rospy.get_param("~timeout", RUN.pybullet_timeout_s))
        monitor = RunMonitor(robots, task_file, scenario_file)
        robots = monitor.robots
    except KeyError as err:
        print(f"{PROG}: error: missing required parameter {err}", file=sys.stderr)
        return 2
    except (InputError, ValueError) as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    out = rospy.get_param("~json", "")
    deadline = time.monotonic() + timeout
    while not rospy.is_shutdown() and not monitor.complete() and time.monotonic() < deadline:
        time.sleep(0.05)
    stopped = rospy.is_shutdown()
    if not stopped:
        time.sleep(0.3)  # the last pose messages after the final place
    completed = monitor.complete()
    run = monitor.report(completed)
    print(execution_table(executions_from_dicts(run["executions"]),
                          title=f"{run['task']} on {run['scenario']} ({', '.join(robots)})"), flush=True)
    print(f"makespan {run['makespan']:.2f} s (sim time), completed: {completed}", flush=True)
    for violation in run["violations"]:
        print(f"VIOLATION: {violation}", flush=True)
    if not completed:
        why = "the launch ended first" if stopped else f"still unfinished after timeout:={timeout:g} s"
        print(f"{PROG}: the task was not completed: {why}", file=sys.stderr, flush=True)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(run, indent=1) + "\n")
        print(f"wrote {out}", flush=True)
    if not (completed and not run["violations"]):
        return 1
    if end_launch():
        wait_until = time.monotonic() + STOP_WAIT_S
        while not rospy.is_shutdown() and time.monotonic() < wait_until:
            time.sleep(0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main())
