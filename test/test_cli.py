"""Command-line tools: bad input gives one clear line and exit status 2, never a traceback."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow  # runs run_experiment as a process

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, str(ROOT / "scripts" / "run_experiment")]


def run(*args, cwd=ROOT):
    return subprocess.run([*RUN, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("task_text, expected", [
    ("name: x\nroot: {XOR: [PickAndPlace(Cup)]}\n", "unknown node kind"),
    ("name: x\nroot: {AND: []}\n", "empty"),
    ("name: x\nroot: {AND: [PickAndPlce(Cup)]}\n", "PickAndPlace"),
    ("name: x\nroot: {AND: [PickAndPlace(Cup), PickAndPlace(Cup)]}\n", "twice"),
    ("{{{ not yaml", "YAML"),
])
def test_bad_task_file_exit_2_with_file_and_reason(tmp_path, task_text, expected):
    task = tmp_path / "bad.yaml"
    task.write_text(task_text)
    result = run("--task", str(task), "--scenario", "config/scenarios/tea_time_1.yaml")
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert str(task) in result.stderr and expected in result.stderr, result.stderr


def test_object_the_scenario_lacks_names_the_scenario_file(tmp_path):
    task = tmp_path / "unicorn.yaml"
    task.write_text("name: x\nroot: {AND: [PickAndPlace(Unicorn)]}\n")
    result = run("--task", str(task), "--scenario", "config/scenarios/tea_time_1.yaml")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "config/scenarios/tea_time_1.yaml: objects:" in result.stderr and "Unicorn" in result.stderr


def test_missing_file_is_a_clear_error(tmp_path):
    result = run("--task", str(tmp_path / "nope.yaml"), "--scenario", "config/scenarios/simple_1.yaml")
    assert result.returncode == 2 and "nope.yaml" in result.stderr and "Traceback" not in result.stderr


def test_help_describes_the_command():
    result = run("--help")
    assert result.returncode == 0 and "--scenario" in result.stdout and "--json" in result.stdout


def test_then_on_simple_1_prints_table_and_writes_json(tmp_path):
    out = tmp_path / "out.json"
    result = run("--task", "config/tasks/then.yaml", "--scenario", "config/scenarios/simple_1.yaml",
                 "--real-time-factor", "20", "--json", str(out))
    assert result.returncode == 0, result.stderr
    doc = json.loads(out.read_text())
    assert set(doc) >= {"task", "scenario", "robots", "executions", "makespan", "completed", "violations"}
    assert doc["completed"] and doc["violations"] == [] and doc["robots"] == ["pr2", "baxter"]
    order = [e["behavior"] for e in sorted(doc["executions"], key=lambda e: e["start"])]
    assert order == [f"PickAndPlace({o})" for o in ("Left_Bread", "Meat", "Lettuce", "Right_Bread")]
    for line in order:
        assert line in result.stdout
    assert doc["makespan"] == pytest.approx(max(e["end"] for e in doc["executions"]), abs=1e-3)


# --- every script: --help without a master, and a clear error without one ----------------------

SCRIPTS = sorted(p.name for p in (ROOT / "scripts").iterdir() if p.is_file() and p.stat().st_mode & 0o111)
# Scripts that need no ROS master: run_experiment starts its own (pybullet) or none (kinematic).
NO_MASTER_NEEDED = {"analyze_bag", "make_team_keys", "robot_description", "run_experiment", "train_vision"}
# What a ROS script needs on its command line to get as far as looking for the master.
ARGS_TO_REACH_THE_MASTER = {"after_clock": ["rosbag", "record", "-a"]}
NO_MASTER = "http://127.0.0.1:9"  # the discard port: nothing listens there


def script(name, *args, env=None, timeout=60):
    env = dict(os.environ if env is None else env, ROS_MASTER_URI=NO_MASTER)
    return subprocess.run([sys.executable, str(ROOT / "scripts" / name), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_every_script_is_classified():
    assert NO_MASTER_NEEDED <= set(SCRIPTS)
    assert len(SCRIPTS) >= 10, SCRIPTS


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_prints_usage_and_exits_0_without_a_master(name, tmp_path):
    result = script(name, "--help", env=dict(os.environ, TMPDIR=str(tmp_path)))
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage:") or "\nusage:" in result.stdout, result.stdout
    assert "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == [], "--help should make nothing"


@pytest.mark.parametrize("name", sorted(set(SCRIPTS) - NO_MASTER_NEEDED))
def test_ros_script_without_a_master_says_so_in_one_line_and_exits_2(name):
    result = script(name, *ARGS_TO_REACH_THE_MASTER.get(name, []))
    assert result.returncode == 2, (result.stdout, result.stderr)
    errors = [line for line in result.stderr.splitlines() if line and not line.startswith("pybullet build time")]
    assert len(errors) == 1 and errors[0].startswith(f"{name}: error: no ROS master at {NO_MASTER}"), errors


# --- bad values are bad input -----------------------------------------------------------------

@pytest.mark.parametrize("args, flag", [
    (["--real-time-factor", "-1"], "--real-time-factor"),
    (["--real-time-factor", "0"], "--real-time-factor"),
    (["--real-time-factor", "nan"], "--real-time-factor"),
    (["--loop-hz", "0"], "--loop-hz"),
    (["--loop-hz", "-20"], "--loop-hz"),
    (["--robot-speed", "0"], "--robot-speed"),
    (["--timeout", "-1"], "--timeout"),
    (["--sim", "pybullet", "--real-time-factor", "-1"], "--real-time-factor"),
    (["--sim", "pybullet", "--loop-hz", "0"], "--loop-hz"),
])
def test_bad_rate_or_speed_is_one_line_and_exit_2(args, flag):
    result = run("--task", "config/tasks/then.yaml", "--scenario", "config/scenarios/simple_1.yaml", *args)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"run_experiment: error: {flag}: must be"), lines


def test_old_names_are_refused():
    for old in ("--speed", "--rate"):
        result = run("--task", "config/tasks/then.yaml", "--scenario", "config/scenarios/simple_1.yaml", old, "5")
        assert result.returncode == 2 and "unrecognized arguments" in result.stderr, result.stderr


def test_two_objects_at_one_start_position_are_refused_before_the_simulator_starts(tmp_path):
    doc = yaml.safe_load((ROOT / "config/scenarios/simple_1.yaml").read_text())
    first, second = list(doc["objects"])[:2]
    doc["objects"][second]["position"] = list(doc["objects"][first]["position"])
    scenario = tmp_path / "crowded.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    result = run("--sim", "pybullet", "--task", "config/tasks/then.yaml", "--scenario", str(scenario))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{scenario}: objects.{second}.position: {second} starts 0.0 cm from {first}" in lines[0]


# --- an interrupted run cleans up ---------------------------------------------------------------

def processes_with(tmpdir: Path) -> list[int]:
    """Processes whose environment carries this TMPDIR: everything a run started inherits it."""
    marker = f"TMPDIR={tmpdir}".encode()
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit() and int(proc.name) != os.getpid():
            try:
                if marker in (proc / "environ").read_bytes().split(b"\0"):
                    found.append(int(proc.name))
            except OSError:
                continue  # gone, or not ours to read
    return found


def wait_for(predicate, what, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_ends_every_robot_and_removes_the_run_keys(tmp_path, signum):
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    env = dict(os.environ, TMPDIR=str(tmpdir))
    proc = subprocess.Popen([*RUN, "--task", "config/tasks/tea_time.yaml", "--scenario",
                             "config/scenarios/tea_time_1.yaml", "--real-time-factor", "1"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # The run is under way: both robots are up and one has started a step (its journal says so).
        wait_for(lambda: len(processes_with(tmpdir)) >= 3 and any(
            j.stat().st_size > 0 for j in tmpdir.glob("mrtt_run_*/*.journal")), "a robot at work")
        assert list(tmpdir.glob("mrtt_run_*/keys/*.key_secret"))
        # The robots, not their receive processes (each robot reads its peers in a process of its own).
        robots = [pid for pid in processes_with(tmpdir) if pid != proc.pid
                  and b"kinematic_robot" in Path(f"/proc/{pid}/cmdline").read_bytes()]
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, (out, err)
    assert f"stopped by {signal.Signals(signum).name}" in err and "Traceback" not in err, err
    assert len(robots) == 2, robots
    assert processes_with(tmpdir) == [], "robot processes outlived the run"
    assert list(tmpdir.iterdir()) == [], "the run's keys and journals should be removed"


def test_rospys_teardown_race_warning_is_a_debug_line_and_other_warnings_stay(caplog):
    import logging

    from multi_robot_task_tree.ros.cli import TeardownRace

    logger = logging.getLogger("test_teardown_race")
    logger.addFilter(TeardownRace())
    with caplog.at_level(logging.DEBUG, logger="test_teardown_race"):
        logger.warning("Inbound TCP/IP connection failed: %s",
                       "connection from sender terminated before handshake header received. 0 bytes were received.")
        logger.warning("Inbound TCP/IP connection failed: [Errno 104] Connection reset by peer")
    assert [r.levelname for r in caplog.records] == ["DEBUG", "WARNING"]
