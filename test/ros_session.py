"""A roscore of the test's own (``processes.start_roscore``) with what the sim-side tests do on it: the
robots' descriptions and robot_state_publishers as the launch file sets them up, logged processes,
waiting for a topic, and rospy checks run as client scripts (rospy's node can be initialised only once
per process, so a check that needs rospy runs in a process of its own)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from processes import start_roscore

ROOT = Path(__file__).resolve().parents[1]
RSP = "/usr/lib/robot_state_publisher/robot_state_publisher"


class RosSession:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.ros = start_roscore(tmp)
        self.env = self.ros.env
        self.master = self.ros.proxy

    def start(self, args: list[str], name: str) -> subprocess.Popen:
        """Start a process against this master, its output in ``<tmp>/<name>.log``."""
        return self.ros.start(args, log=self.tmp / f"{name}.log", cwd=self.tmp)

    def log(self, name: str) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text()[-4000:] if path.exists() else ""

    def set_param(self, name: str, value) -> None:
        code, message, _ = self.master.setParam("/test", name, value)
        assert code == 1, message

    def robot_descriptions(self, robots=("pr2", "baxter")) -> None:
        """``/<robot>/robot_description`` from urdf/, as the launch file sets it."""
        for robot in robots:
            out = subprocess.run([sys.executable, str(ROOT / "scripts" / "robot_description"),
                                  str(ROOT / "urdf" / f"{robot}.urdf")], capture_output=True, text=True, check=True)
            self.set_param(f"/{robot}/robot_description", out.stdout)

    def robot_state_publishers(self, robots=("pr2", "baxter")) -> None:
        for robot in robots:
            self.start([RSP, f"__ns:=/{robot}", f"_tf_prefix:={robot}"], f"rsp_{robot}")

    def start_sim(self, scenario, real_time_factor: float, vision_rate: float,
                  ready_topic: str = "/pr2/joint_states") -> subprocess.Popen:
        """The sim side as the launch file starts it: sim time, both robots' descriptions and
        robot_state_publishers, then ``sim_node`` on ``scenario``; returns once ``ready_topic`` is up."""
        self.set_param("/use_sim_time", True)
        self.robot_descriptions()
        self.robot_state_publishers()
        sim = self.start(["rosrun", "multi_robot_task_tree", "sim_node", f"_scenario:={scenario}",
                          f"_real_time_factor:={real_time_factor}", f"_vision_rate:={vision_rate}"], "sim")
        self.wait_for_topic(ready_topic, proc=sim, name="sim")
        return sim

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
        self.ros.stop_all()
