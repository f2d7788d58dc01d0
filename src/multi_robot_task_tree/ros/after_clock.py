"""Start a node once simulated time has begun: ``after_clock PKG TYPE [ARGS...]``.

The launch starts the recorder together with the sim node, which publishes ``/clock``. A roscpp node
such as ``rosbag record`` that starts first, with ``/use_sim_time`` set, waits for the clock and warns
that none is published. This wrapper waits for the first ``/clock`` message, then replaces itself
with the node (``exec``: the same process, so roslaunch supervises and stops the node itself), passing
ARGS and the ROS remappings roslaunch gave (``__name:=``, ``__log:=``) unchanged.

Options: none of its own besides --help; everything after TYPE belongs to the node.
"""

from __future__ import annotations

import argparse
import os
import sys

import rospy
from rosgraph_msgs.msg import Clock

from .cli import node_parser, require_master

PROG = "after_clock"


def parser() -> argparse.ArgumentParser:
    ap = node_parser(PROG, __doc__)
    ap.add_argument("package", help="the node's package, e.g. rosbag")
    ap.add_argument("type", help="the node's executable in that package, e.g. record")
    ap.add_argument("args", nargs=argparse.REMAINDER, help="the node's own arguments")
    return ap


def exec_after_clock(prog: str, executable: str, args: list[str]) -> int:
    """Wait for the first ``/clock`` message, then replace this process with ``executable args``; 0 if
    the launch ended before the clock started (nothing to run)."""
    # An anonymous node of our own, so that the node exec'd below gets the name roslaunch gave it.
    rospy.init_node(prog, anonymous=True, argv=[], disable_rosout=True)
    try:
        rospy.wait_for_message("/clock", Clock)
    except rospy.ROSInterruptException:
        return 0
    rospy.signal_shutdown("the clock runs")
    os.execv(executable, [executable, *args])
    return 1  # not reached: execv replaces this process or raises


def find_executable(prog: str, package: str, node_type: str) -> str | None:
    """The node's executable, or None after one line saying so."""
    import roslib.packages

    found = roslib.packages.find_node(package, node_type)
    if not found:
        print(f"{prog}: error: no executable {node_type!r} in package {package!r}", file=sys.stderr)
        return None
    return found[0]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # Only the leading --help is ours: a node's own -h after TYPE is the node's.
    args = parser().parse_args(argv[:1] if argv[:1] in (["-h"], ["--help"]) else argv)
    executable = find_executable(PROG, args.package, args.type)
    if executable is None:
        return 2
    require_master(PROG, argv)
    return exec_after_clock(PROG, executable, args.args)


if __name__ == "__main__":
    sys.exit(main())
