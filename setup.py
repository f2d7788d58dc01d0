"""Python package set-up, driven by catkin (catkin_python_setup in CMakeLists.txt)."""
from catkin_pkg.python_setup import generate_distutils_setup
from setuptools import setup

setup(**generate_distutils_setup(
    packages=[
        "multi_robot_task_tree",
        "multi_robot_task_tree.tree",
        "multi_robot_task_tree.peers",
        "multi_robot_task_tree.robot",
        "multi_robot_task_tree.behaviours",
        "multi_robot_task_tree.sim",
        "multi_robot_task_tree.vision",
        "multi_robot_task_tree.analysis",
        "multi_robot_task_tree.ros",
        "multi_robot_task_tree.apps",
    ],
    package_dir={"": "src"},
))
