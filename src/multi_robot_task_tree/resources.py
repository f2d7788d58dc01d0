"""Where the package's data files are: the URDFs, the vision model, task and scenario files, launch
files and message definitions.

Found the ROS way: the package's directory as ``rospkg`` (``rospack find``) knows it from
``ROS_PACKAGE_PATH`` — the source tree in a devel space, ``share/multi_robot_task_tree`` in an install
space (``catkin_make install`` puts ``config/``, ``launch/``, ``msg/`` and ``urdf/`` there). Without ROS
(``analyze_bag`` from a plain venv), the source tree this module runs from. Code never computes a data
path from its own file's location: one module answers, so an installed package finds what it ships.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

PACKAGE = "multi_robot_task_tree"


@cache
def find_package_dir() -> Path | None:
    """The package's directory (holding package.xml), or None where neither ROS nor a checkout has it."""
    try:
        import rospkg

        return Path(rospkg.RosPack().get_path(PACKAGE)).resolve()
    except ImportError:
        pass  # no ROS Python packages at all
    except rospkg.ResourceNotFound:
        pass  # ROS, but no workspace with this package sourced
    checkout = Path(__file__).resolve().parents[2]  # <checkout>/src/multi_robot_task_tree/resources.py
    return checkout if (checkout / "package.xml").is_file() else None


def package_dir() -> Path:
    """The package's directory; FileNotFoundError with what to do when it cannot be found."""
    found = find_package_dir()
    if found is None:
        raise FileNotFoundError(f"cannot find the {PACKAGE} package's files: source the setup.bash of a catkin "
                                f"workspace that has it (ROS_PACKAGE_PATH), or run from its source tree")
    return found


def package_file(*parts: str) -> Path:
    """A path inside the package, e.g. ``package_file("urdf", "pr2.urdf")`` (it need not exist)."""
    return package_dir().joinpath(*parts)
