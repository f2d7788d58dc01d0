"""A ROS user's own workspace: the package cloned into a catkin workspace's src/, ``catkin_make install``,
then the demo launched from the install space alone (no source tree on any path).

The launch runs with its defaults for task and scenario (found with $(find) in the install space's
share directory), vision on (the model file from share/), recorded (the bag's message definitions from
share/msg); ``analyze_bag`` from the install space then reads the bag.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from multi_robot_task_tree.peers.transport import free_ports

pytestmark = pytest.mark.slow  # a catkin build and a launch

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / "build" / "venv"
PACKAGE = "multi_robot_task_tree"


def in_install_space(ws: Path, command: str, timeout: float) -> subprocess.CompletedProcess:
    """``command`` in bash with only the install space and the venv: a clean environment, not ours."""
    env = {"HOME": os.environ.get("HOME", "/root"), "PATH": "/usr/bin:/bin", "LANG": "C.UTF-8",
           "TMPDIR": str(ws / "tmp"), "ROS_HOME": str(ws / "ros_home")}
    script = f"source {ws}/install/setup.bash && source {VENV}/bin/activate && cd {ws / 'run'} && {command}"
    return subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def install_space(tmp_path_factory):
    if shutil.which("catkin_make", path="/usr/bin:/bin") is None:
        pytest.skip("no catkin_make (Debian's catkin package)")
    ws = tmp_path_factory.mktemp("catkin_ws")
    (ws / "src").mkdir()
    (ws / "src" / PACKAGE).symlink_to(ROOT)  # as a clone in src/ would be; build/ holds a CATKIN_IGNORE
    for folder in ("tmp", "ros_home", "run"):
        (ws / folder).mkdir()
    build = subprocess.run(["catkin_make", "install", "-DPYTHON_EXECUTABLE=/usr/bin/python3",
                            "-DCATKIN_ENABLE_TESTING=OFF"], cwd=ws, capture_output=True, text=True, timeout=900,
                           env={"HOME": os.environ.get("HOME", "/root"), "PATH": "/usr/bin:/bin", "LANG": "C.UTF-8"})
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return ws


def test_install_space_holds_the_package_files(install_space):
    share = install_space / "install" / "share" / PACKAGE
    for relative in ("package.xml", "launch/two_robot_demo.launch", "urdf/pr2.urdf", "urdf/baxter.urdf",
                     "config/tasks/tea_time.yaml", "config/scenarios/tea_time_1.yaml",
                     "config/vision/model.joblib", "msg/TreeState.msg"):
        assert (share / relative).is_file(), relative
    scripts = {p.name for p in (install_space / "install" / "lib" / PACKAGE).iterdir()}
    assert scripts == {p.name for p in (ROOT / "scripts").iterdir()}
    found = in_install_space(install_space, "python -c 'import multi_robot_task_tree as m, multi_robot_task_tree."
                                            "resources as r; print(m.__file__); print(r.package_dir())'", 60)
    module, package = found.stdout.split()
    assert module.startswith(str(install_space / "install")), found
    assert package == str(share), found


@pytest.mark.timeout(900)
def test_demo_runs_from_the_install_space(install_space):
    master, *ports = free_ports(3)
    run_json, bag = install_space / "run" / "run.json", install_space / "run" / "run.bag"
    launch = in_install_space(install_space, f"roslaunch -p {master} {PACKAGE} two_robot_demo.launch "
                                             f"real_time_factor:=0 vision:=true record:=true bag:=run.bag "
                                             f"json:=run.json ports:={ports[0]},{ports[1]}", 600)
    output = launch.stdout + launch.stderr
    assert launch.returncode == 0, output[-4000:]
    run = json.loads(run_json.read_text())
    assert run["completed"] and run["violations"] == [], output[-4000:]
    share = install_space / "install" / "share" / PACKAGE
    assert f"(model {share}/config/vision/model.joblib)" in output, "the vision model should come from share/"
    for unwanted in ("REQUIRED process", "Traceback", "WARN", "escalating"):
        assert unwanted not in output, output[-4000:]
    assert list((install_space / "tmp").iterdir()) == [], "the run's keys should be removed"
    analysed = in_install_space(install_space, f"rosrun {PACKAGE} analyze_bag --no-plots {bag} --out out", 300)
    assert analysed.returncode == 0, analysed.stderr
    assert json.loads((install_space / "run" / "out" / "run.json").read_text())["completed"] is True
