"""What the tests share: a ROS master of their own (``processes.py`` has the helpers around it), the
vision model, and the ``slow`` mark.

``make test`` runs everything; ``make check`` leaves out the tests marked ``slow`` (those that start
robot processes, roslaunch, pybullet worlds or the vision renderer, each taking seconds): what is left
runs in well under a minute and covers the algorithm, the loaders, the analysis and the wire format.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from processes import RosMaster, start_roscore


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "slow: starts processes, a ROS master, pybullet or the renderer (seconds each); "
        "make check leaves these out, make test runs them",
    )


# --- ROS -----------------------------------------------------------------------------------------------
@pytest.fixture
def ros_master(tmp_path: Path) -> Iterator[RosMaster]:
    """A roscore for this test alone; it and every process started through it are stopped afterwards."""
    master = start_roscore(tmp_path)
    try:
        yield master
    finally:
        master.stop_all()


# --- vision --------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def model():
    """The shipped vision model (``vision.model_file.load_model()``), loaded once for every test that
    classifies."""
    from multi_robot_task_tree.vision.model_file import load_model

    return load_model()
