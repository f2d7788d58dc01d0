"""The launch file as its documentation says, and run_experiment's pybullet runs around it.

Real roslaunch on a master of its own (a free port), real nodes; every run's TMPDIR is a fresh folder,
so what the run leaves behind (keys) and what outlives it (processes: they inherit TMPDIR) shows.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from multi_robot_task_tree.peers.transport import free_ports

pytestmark = pytest.mark.slow  # roslaunch, pybullet, robot processes

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ["multi_robot_task_tree", "two_robot_demo.launch"]  # team.launch by its old name, as the README shows it
# What a clean run never shows: roslaunch's banner for a died required node, its escalation to
# SIGTERM/SIGKILL, a Python traceback, a warning (rosbag's "no clock published" among them).
UNCLEAN = ("REQUIRED process", "escalating", "Traceback", "WARN", "KeyboardInterrupt")


def processes_with(tmpdir: Path) -> list[int]:
    marker = f"TMPDIR={tmpdir}".encode()
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit() and int(proc.name) != os.getpid():
            try:
                if marker in (proc / "environ").read_bytes().split(b"\0"):
                    found.append(int(proc.name))
            except OSError:
                continue
    return found


def fresh_tmpdir(tmp_path: Path) -> Path:
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    return tmpdir


def roslaunch(tmp_path: Path, tmpdir: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    master, *ports = free_ports(3)
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{master}", TMPDIR=str(tmpdir))
    return subprocess.run(["roslaunch", "-p", str(master), *LAUNCH, f"ports:={ports[0]},{ports[1]}", *args],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def ros_args(launch: str) -> str:
    listing = subprocess.run(["roslaunch", "--ros-args", "multi_robot_task_tree", launch], capture_output=True,
                             text=True, timeout=60)
    assert listing.returncode == 0, listing.stderr
    assert "undocumented" not in listing.stdout, listing.stdout
    return listing.stdout


def test_every_argument_is_documented_and_none_claims_to_be_required():
    listing = ros_args(LAUNCH[1])
    assert "Required Arguments" not in listing, listing
    names = set(re.findall(r"^  (\w+) \(default", listing, re.M))
    assert {"task", "scenario", "real_time_factor", "loop_hz", "team_file", "json", "record", "bag", "ports"} <= names
    assert not names & {"rate", "loop_rate", "speed"}, "one name, one meaning: the old names are gone"
    assert not names & {"pr2_port", "baxter_port"}, "a port per robot of any team, not one argument per robot"
    launch = ROOT / "launch"
    assert (launch / LAUNCH[1]).resolve() == (launch / "team.launch").resolve(), "team.launch by its old name"


def test_the_per_robot_launch_and_the_replay_document_every_argument():
    robot = ros_args("robot.launch")
    assert set(re.findall(r"^  (\w+):", robot, re.M)) == {"robot", "task", "scenario"}, "only these are required"
    assert {"team_file", "run_keys", "plain", "team", "loop_hz", "allocation", "object_source", "min_subscribers",
            "vision_node"} <= set(re.findall(r"^  (\w+) \(default", robot, re.M))
    replay = ros_args("replay.launch")
    assert "Required Arguments" not in replay
    assert {"bag", "scenario", "rate", "rviz"} <= set(re.findall(r"^  (\w+) \(default", replay, re.M))


@pytest.mark.timeout(400)
def test_launch_with_documented_arguments_only_runs_authenticated_and_ends_cleanly(tmp_path):
    tmpdir = fresh_tmpdir(tmp_path)
    out = tmp_path / "run.json"
    # Relative paths, as a user in the repository would type them.
    result = roslaunch(tmp_path, tmpdir, "task:=config/tasks/or.yaml", "scenario:=config/scenarios/simple_3.yaml",
                       "real_time_factor:=0", f"json:={out}")
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    run = json.loads(out.read_text())
    assert run["completed"] and run["violations"] == [], output[-3000:]
    assert "CURVE links" in output and "PLAIN" not in output
    for unclean in UNCLEAN:
        assert unclean not in output, output[-3000:]
    assert list(tmpdir.iterdir()) == [], "the keys made for the run should be removed"
    assert processes_with(tmpdir) == []


@pytest.mark.timeout(300)
def test_a_robot_node_that_exits_ends_the_launch_with_the_reason(tmp_path):
    tmpdir = fresh_tmpdir(tmp_path)
    missing = tmp_path / "nowhere" / "team.yaml"
    result = roslaunch(tmp_path, tmpdir, "real_time_factor:=0", f"team_file:={missing}")
    output = result.stdout + result.stderr
    assert re.search(r"REQUIRED process \[(pr2|baxter)/task_tree-\d+\] has died!\s*\n.*exit code 2", output), \
        output[-3000:]
    errors = [line for line in output.splitlines() if "robot_node" in line and "error:" in line]
    assert errors and str(missing) in errors[0], output[-3000:]
    assert "--team-file" not in output, "the reason in the words of the launch, not of a command line"
    assert processes_with(tmpdir) == []


RUN = [sys.executable, str(ROOT / "scripts" / "run_experiment"), "--sim", "pybullet"]


@pytest.mark.timeout(400)
def test_a_recorded_run_names_its_bag_after_its_json_and_ends_cleanly(tmp_path):
    tmpdir = fresh_tmpdir(tmp_path)
    out = tmp_path / "runs" / "20250101_120000_or_simple_3.json"
    result = subprocess.run([*RUN, "--task", "config/tasks/or.yaml", "--scenario", "config/scenarios/simple_3.yaml",
                             "--real-time-factor", "0", "--json", str(out)], cwd=ROOT,
                            env=dict(os.environ, TMPDIR=str(tmpdir)), capture_output=True, text=True, timeout=360)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    run = json.loads(out.read_text())
    assert run["completed"] and run["bag"] == str(out.with_suffix(".bag")), run
    assert out.with_suffix(".bag").is_file()
    info = subprocess.run(["rosbag", "info", str(out.with_suffix(".bag"))], capture_output=True, text=True,
                          timeout=60).stdout
    for topic in ("/pr2/joint_states", "/baxter/joint_states", "/tf", "/tf_static", "/sim/scene"):
        assert f"{topic} " in info, info  # what a replay in rviz needs: the arms' joints and TF
    for unclean in UNCLEAN:
        assert unclean not in output, output[-3000:]
    assert output.count("makespan") == 2, "the table once (the run monitor's), then run_experiment's summary"
    assert list(tmpdir.iterdir()) == [] and processes_with(tmpdir) == []


@pytest.mark.timeout(300)
def test_sigterm_to_a_pybullet_run_ends_the_launch_and_removes_its_keys(tmp_path):
    tmpdir = fresh_tmpdir(tmp_path)
    proc = subprocess.Popen([*RUN, "--task", "config/tasks/tea_time.yaml", "--scenario",
                             "config/scenarios/tea_time_1.yaml", "--no-record", "--quiet"], cwd=ROOT,
                            env=dict(os.environ, TMPDIR=str(tmpdir)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(tmpdir.glob("mrtt_keys_*/team.yaml")) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert list(tmpdir.glob("mrtt_keys_*/team.yaml")), "the launch should have made its keys"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "stopped by SIGTERM" in err and "Traceback" not in err, err
    assert processes_with(tmpdir) == [], "a process of the launch outlived it"
    assert list(tmpdir.iterdir()) == [], "the launch's keys should be removed"
