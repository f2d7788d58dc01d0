"""A ROS master of its own on a free port, and the processes a test starts on it (each in its own process
group, logged to a file, stopped SIGINT first). Checks that need rospy run as separate client scripts
(``run_client``), because rospy's node can be initialised only once per process."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RSP = "/usr/lib/robot_state_publisher/robot_state_publisher"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 15.0) -> None:
    """Stop a process group this test started: ``sig`` first (SIGINT: a clean ROS shutdown), then SIGKILL."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, sig)
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5)
    except ProcessLookupError:
        pass


class RosSession:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.port = free_port()
        self.env = dict(os.environ)
        self.env.update(ROS_MASTER_URI=f"http://127.0.0.1:{self.port}", ROS_IP="127.0.0.1",
                        ROS_LOG_DIR=str(tmp / "log"), ROS_HOME=str(tmp / "ros_home"))
        self.env.pop("ROS_HOSTNAME", None)
        self.procs: list[tuple[subprocess.Popen, Path]] = []
        core = self.start(["roscore", "-p", str(self.port)], "roscore")
        self.master = xmlrpc.client.ServerProxy(self.env["ROS_MASTER_URI"])
        deadline = time.time() + 30
        while True:
            try:
                self.master.getSystemState("/test")
                break
            except OSError:
                if time.time() > deadline or core.poll() is not None:
                    self.close()
                    raise AssertionError("roscore did not come up") from None
                time.sleep(0.1)

    def start(self, args: list[str], name: str) -> subprocess.Popen:
        log = self.tmp / f"{name}.log"
        proc = subprocess.Popen(args, env=self.env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                                start_new_session=True, cwd=self.tmp)
        self.procs.append((proc, log))
        return proc

    def log(self, name: str) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text()[-4000:] if path.exists() else ""

    def set_param(self, name: str, value) -> None:
        code, message, _ = self.master.setParam("/test", name, value)
        assert code == 1, message

    def robot_descriptions(self, robots=("pr2", "baxter")) -> None:
        """``/<robot>/robot_description`` from urdf/, as the launch file sets it."""
        for robot in robots:
            self.set_param(f"/{robot}/robot_description", (ROOT / "urdf" / f"{robot}.urdf").read_text())

    def robot_state_publishers(self, robots=("pr2", "baxter")) -> None:
        for robot in robots:
            self.start([RSP, f"__ns:=/{robot}", f"_tf_prefix:={robot}"], f"rsp_{robot}")

    def wait_for_topic(self, topic: str, timeout: float = 60.0, proc: subprocess.Popen | None = None,
                       name: str = "") -> None:
        deadline = time.time() + timeout
        while time.time() < deadline:
            _, _, (publishers, _, _) = self.master.getSystemState("/test")
            if any(t == topic and nodes for t, nodes in publishers):
                return
            if proc is not None and proc.poll() is not None:
                break
            time.sleep(0.2)
        raise AssertionError(f"{topic} never appeared:\n{self.log(name)}")

    def run(self, *cmd: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=timeout, cwd=self.tmp)

    def run_client(self, script: str, *args: str, timeout: float = 120.0) -> dict:
        """Run a rospy client script; it prints one JSON object as its last line, which is returned."""
        out = subprocess.run([sys.executable, "-c", script, *args], env=self.env, capture_output=True,
                             text=True, timeout=timeout, cwd=self.tmp)
        lines = out.stdout.strip().splitlines()
        assert out.returncode == 0 and lines, f"client failed ({out.returncode}):\n{out.stdout}\n{out.stderr}"
        return json.loads(lines[-1])

    def close(self) -> None:
        for proc, _ in reversed(self.procs):
            stop(proc)
