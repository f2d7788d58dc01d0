"""The analysis against real ROS parts: a master on a free port, rospy publishers, the real
``rosbag`` recorder (stopped cleanly, and killed to leave ``.bag.active``), and ``watch_tree`` live.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from multi_robot_task_tree.analysis.bag import read_bag
from multi_robot_task_tree.analysis.timeline import Execution
from multi_robot_task_tree.errors import InputError

pytestmark = pytest.mark.slow  # a roscore, the real recorder, watch_tree

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ["pr2", "baxter"]
RUN = [
    ("pr2", "Cup", 0.2, 1.0),
    ("baxter", "Left_Bread", 0.2, 1.2),
    ("pr2", "Sugar", 1.0, 1.8),
    ("baxter", "Lettuce", 1.2, 2.0),
    ("pr2", "Tea", 1.8, 2.6),
    ("baxter", "Right_Bread", 2.0, 2.8),
]
UNTIL = 3.2

# Publishes the scripted run as the robot nodes would: one TreeState per robot per cycle, stamped now.
PUBLISHER = r"""
import sys, time
import rospy
sys.path.insert(0, TEST_DIR)
from synthetic_bags import scripted_states
from multi_robot_task_tree.msg import TreeState
from multi_robot_task_tree.ros.conversions import tree_state_msg
from multi_robot_task_tree.analysis.timeline import Execution
from multi_robot_task_tree.tree.loader import load_task

task, wait_for, until = sys.argv[1], sys.argv[2].split(","), float(sys.argv[3])
runs = [Execution(r, f"PickAndPlace({o})", o, s, e) for r, o, s, e in RUN]
states = scripted_states(load_task(task), runs, ROBOTS, rate_hz=20.0, until=until)
rospy.init_node("scripted_robots")
pubs = {r: rospy.Publisher(f"/{r}/task_tree/state", TreeState, queue_size=1000) for r in ROBOTS}
deadline = time.time() + 20
while any(pubs[r].get_num_connections() < 1 for r in wait_for) and time.time() < deadline:
    time.sleep(0.05)
time.sleep(0.3)
frames = sorted(((s.stamp, r, s) for r, fs in states.items() for s in fs), key=lambda x: x[0])
t0 = time.time()
for t, robot, snap in frames:
    delay = t0 + t - time.time()
    if delay > 0:
        time.sleep(delay)
    msg = tree_state_msg(snap.tree, robot=snap.robot, cycle=snap.cycle, busy=snap.busy, running=snap.running,
                         threshold=snap.threshold, stamp=rospy.Time.now())
    pubs[robot].publish(msg)
print("published", len(frames), flush=True)
time.sleep(0.5)
"""


def recorder_binary() -> str:
    for candidate in ("/opt/ros/noetic/lib/rosbag/record", "/usr/lib/rosbag/record"):
        if os.access(candidate, os.X_OK):
            return candidate
    raise AssertionError("the rosbag recorder is not installed (make setup installs python3-rosbag)")


@pytest.fixture
def ros_env(ros_master):
    return ros_master.env


def start_publisher(env, wait_for: list[str], until: float = UNTIL, run: list = RUN) -> subprocess.Popen:
    """Publish the scripted run once each robot in ``wait_for`` has a subscriber."""
    code = f"RUN = {run!r}\nROBOTS = {ROBOTS!r}\nTEST_DIR = {str(ROOT / 'test')!r}\n" + PUBLISHER
    return subprocess.Popen(
        [sys.executable, "-c", code, str(ROOT / "config/tasks/tea_time.yaml"), ",".join(wait_for), str(until)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def start_recorder(env, path: Path) -> subprocess.Popen:
    topics = [f"/{r}/task_tree/state" for r in ROBOTS]
    return subprocess.Popen(
        [recorder_binary(), "-O", str(path), *topics], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def scripted() -> list[Execution]:
    return [Execution(r, f"PickAndPlace({o})", o, s, e) for r, o, s, e in RUN]


def test_recorded_bag_of_a_live_run(ros_env, tmp_path):
    path = tmp_path / "live.bag"
    recorder = start_recorder(ros_env, path)
    publisher = start_publisher(ros_env, wait_for=ROBOTS)
    out, err = publisher.communicate(timeout=60)
    assert publisher.returncode == 0, err
    time.sleep(0.5)
    recorder.send_signal(signal.SIGINT)  # a clean stop: the recorder writes the index
    recorder.wait(20)
    run = read_bag(path)
    assert not run.truncated
    assert run.robots == ["baxter", "pr2"]
    assert run.completed and run.violations() == []
    want = {(e.robot, e.behavior): e for e in scripted()}
    got = {(e.robot, e.behavior): e for e in run.executions}
    assert got.keys() == want.keys()
    # t0 is the first message (the scripted t=0), so times match to within a cycle plus scheduling.
    for key, e in got.items():
        assert abs(e.start - want[key].start) < 0.12 and abs(e.end - want[key].end) < 0.12, (e, want[key])
    assert all(n > 55 for n in run.state_messages.values())
    info = subprocess.run(["rosbag", "info", str(path)], capture_output=True, text=True, env=ros_env, timeout=60)
    assert info.returncode == 0 and "multi_robot_task_tree/TreeState" in info.stdout


def test_recorder_killed_leaves_bag_active_that_is_still_analysed(ros_env, tmp_path):
    path = tmp_path / "killed.bag"
    recorder = start_recorder(ros_env, path)
    slow = [(robot, obj, 5 * start, 5 * end) for robot, obj, start, end in RUN]  # completes at 14 s
    publisher = start_publisher(ros_env, wait_for=ROBOTS, until=5 * UNTIL, run=slow)
    # Kill the recorder mid-run: as soon as the file it is writing holds the first executions (from 1 s;
    # the run completes at 14 s), whatever the machine's load makes of the timing.
    active = tmp_path / "killed.bag.active"
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            if active.exists() and read_bag(active).executions:
                break
        except InputError:
            pass  # no complete message on disk yet
        time.sleep(0.05)
    recorder.kill()
    recorder.wait(10)
    publisher.kill()  # the rest of the run is not wanted
    publisher.communicate(timeout=60)
    assert active.exists() and not path.exists()
    run = read_bag(active)
    assert run.truncated and run.warnings
    assert any("no usable index" in w for w in run.warnings)
    assert run.robots == ["baxter", "pr2"]
    assert run.executions, "the first executions (from 0.2 s) were recorded before the kill"
    assert not run.completed


def test_watch_tree_once_prints_the_live_tree_and_writes_dot(ros_env, tmp_path):
    publisher = start_publisher(ros_env, wait_for=["baxter"], until=UNTIL)
    dot = tmp_path / "tree.dot"
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts/watch_tree"), "--robot", "baxter", "--once", "--dot", str(dot),
         "--timeout", "30", "--ascii"],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    publisher.communicate(timeout=60)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "/baxter/task_tree/state"
    assert lines[1].startswith("baxter  cycle ")
    assert lines[2].startswith("/_/ AND 0")
    assert any(x.startswith("        --> PickAndPlace(Left_Bread)") for x in lines)
    assert dot.read_text().startswith('digraph "task_tree_baxter"')


def test_watch_tree_once_times_out_without_publisher(ros_env):
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts/watch_tree"), "--once", "--timeout", "1"],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 1
    assert "no message on /pr2/task_tree/state within 1 s" in result.stderr
