"""Processes the tests start: a roscore of their own on a free port, and stopping process groups."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import xmlrpc.client
from dataclasses import dataclass, field
from pathlib import Path

from multi_robot_task_tree.peers.transport import free_ports


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 10.0) -> None:
    """Stop a process group a test started (``start_new_session=True``): ``sig`` first (SIGINT: a clean
    ROS shutdown), SIGKILL if it has not gone after ``timeout`` seconds."""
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


@dataclass
class RosMaster:
    """A roscore of the test's own, on a free port, and the processes the test starts against it."""

    env: dict[str, str]  # the environment that points a process at this master
    port: int
    core: subprocess.Popen
    started: list[subprocess.Popen] = field(default_factory=list)

    @property
    def uri(self) -> str:
        return self.env["ROS_MASTER_URI"]

    @property
    def proxy(self) -> xmlrpc.client.ServerProxy:
        """The master's XML-RPC API (``getSystemState``, ``lookupService``, ...)."""
        return xmlrpc.client.ServerProxy(self.uri)

    def start(self, args: list[str], log: Path | None = None, **popen: object) -> subprocess.Popen:
        """Start a process (its own process group) against this master; it is stopped at the end."""
        if log is not None:
            popen.setdefault("stdout", log.open("w"))
            popen.setdefault("stderr", subprocess.STDOUT)
        proc = subprocess.Popen(args, env=self.env, start_new_session=True, **popen)
        self.started.append(proc)
        return proc

    def stop_all(self) -> None:
        for proc in reversed(self.started):
            stop(proc)
        stop(self.core)


def start_roscore(workdir: Path, timeout_s: float = 20.0) -> RosMaster:
    """``roscore`` on a free port, logs and ROS home under ``workdir``; returns once the master answers."""
    (port,) = free_ports(1)
    env = dict(os.environ)
    env.update(ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1", ROS_LOG_DIR=str(workdir / "log"),
               ROS_HOME=str(workdir / "ros_home"))
    env.pop("ROS_HOSTNAME", None)
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    master = RosMaster(env, port, core)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            master.proxy.getSystemState("/test")
            return master
        except OSError:
            if time.monotonic() > deadline or core.poll() is not None:
                stop(core, signal.SIGKILL)
                raise AssertionError(f"roscore did not come up on port {port}") from None
            time.sleep(0.1)
