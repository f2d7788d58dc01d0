"""Robots on different hosts: two Linux network namespaces joined by a veth pair, an address each
(192.0.2.0/24, the documentation range), the robot processes inside them over real TCP with CURVE.

The namespaces are made by the test and removed after it. Where any step of that is refused (no
CAP_NET_ADMIN; a chroot whose / is not a mount point, where `ip -n NS ...` fails), the test is reported
as skipped with the command and its message, and leaves no namespace, link or mount behind.
"""

import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from multi_robot_task_tree.analysis.executions import executions_from_events
from multi_robot_task_tree.analysis.timeline import check_executions
from multi_robot_task_tree.peers.team import TEAM_FILE, write_team
from multi_robot_task_tree.peers.transport import Endpoint
from multi_robot_task_tree.robot.events import Event
from multi_robot_task_tree.tree.loader import load_task

pytestmark = pytest.mark.slow  # two network namespaces and robot processes

ROOT = Path(__file__).resolve().parents[1]
HOSTS = {"pr2": "192.0.2.1", "baxter": "192.0.2.2"}


NETNS_DIR = Path("/run/netns")


def ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


def is_mount_point(path: Path) -> bool:
    return any(line.split()[4] == str(path) for line in Path("/proc/self/mountinfo").read_text().splitlines())


@pytest.fixture
def two_hosts():
    """Two namespaces joined by a veth pair; skipped, with the reason, wherever one step is refused.

    ``ip netns add`` mounts NETNS_DIR onto itself the first time; that mount is taken back when this
    test made it and no namespace is left in it, so a refused set-up leaves nothing behind.
    """
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2)")
    tag = uuid.uuid4().hex[:6]
    names = {robot: f"mrtt_{robot}_{tag}" for robot in HOSTS}
    ends = {"pr2": f"va{tag}", "baxter": f"vb{tag}"}
    mounted_before = is_mount_point(NETNS_DIR)
    made: list[str] = []
    try:
        try:
            for ns in names.values():
                ip("netns", "add", ns)
                made.append(ns)
            ip("link", "add", ends["pr2"], "type", "veth", "peer", "name", ends["baxter"])
            for robot, ns in names.items():
                ip("link", "set", ends[robot], "netns", ns)
                ip("-n", ns, "addr", "add", f"{HOSTS[robot]}/24", "dev", ends[robot])
                ip("-n", ns, "link", "set", ends[robot], "up")
                ip("-n", ns, "link", "set", "lo", "up")
        except subprocess.CalledProcessError as err:
            pytest.skip(f"network namespaces cannot be set up here: `{' '.join(err.cmd)}` exited "
                        f"{err.returncode}: {err.stderr.strip() or 'no message'}")
        yield names
    finally:
        for ns in made:
            ip("netns", "del", ns, check=False)
        ip("link", "del", ends["pr2"], check=False)  # still here only if it never moved into a namespace
        if not mounted_before and is_mount_point(NETNS_DIR) and not any(NETNS_DIR.iterdir()):
            subprocess.run(["umount", str(NETNS_DIR)], capture_output=True, check=False)


def test_two_robots_on_two_hosts_share_the_tea_time_task(two_hosts, tmp_path):
    team = [Endpoint(robot, host, 5601 + i) for i, (robot, host) in enumerate(HOSTS.items())]
    write_team(tmp_path, team)
    task, scenario = ROOT / "config/tasks/tea_time.yaml", ROOT / "config/scenarios/tea_time_1.yaml"
    t0 = time.time() + 2.0
    procs = {}
    for robot, ns in two_hosts.items():
        cmd = ["ip", "netns", "exec", ns, sys.executable, "-m", "multi_robot_task_tree.apps.kinematic_robot",
               "--task", str(task), "--scenario", str(scenario), "--robot", robot,
               "--team-file", str(tmp_path / TEAM_FILE), "--t0", repr(t0), "--real-time-factor", "20",
               "--out", str(tmp_path / f"{robot}.json"), "--timeout", "60"]
        procs[robot] = subprocess.Popen(cmd, env=dict(os.environ), stderr=subprocess.PIPE, text=True)
    errors = {robot: proc.communicate(timeout=90)[1] for robot, proc in procs.items()}
    for robot, proc in procs.items():
        assert proc.returncode == 0, f"{robot}: {errors[robot]}"
    reports = {robot: json.loads((tmp_path / f"{robot}.json").read_text()) for robot in HOSTS}
    executions = executions_from_events([Event.from_dict(e) for r in reports.values() for e in r["events"]])
    assert {e.robot for e in executions} == set(HOSTS), "both hosts should have worked"
    assert check_executions(load_task(str(task)), executions, completed=True) == []
    # The messages really crossed the veth link, authenticated: each side received the other's.
    for report in reports.values():
        assert report["transport"]["messages_received"] > 0, report["transport"]
