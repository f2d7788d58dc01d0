"""The entry part every ROS script shares: its command line, then the master.

A node's ``--help`` must work anywhere (no master, nothing started), and a node started without a
master must say so at once instead of retrying in ``rospy.init_node`` for ever. So every ROS script's
``main`` begins with :func:`start_node`, before ``rospy.init_node``:

    args = start_node("sim_node", __doc__, argv)     # --help exits 0 here; no master exits 2 here
    init_node("sim")                                 # rospy.init_node, with signal-safe shutdown

ROS remapping arguments (``_param:=value``, ``__name:=...``, ``topic:=other``) are rospy's, not ours:
they are left out of the parse and rospy reads them from ``sys.argv`` as usual.

:func:`init_node` is ``rospy.init_node`` with one change: on SIGINT or SIGTERM (what roslaunch sends
at the end of a launch) rospy's shutdown runs in a thread of its own instead of inside the signal
handler. rospy's own handler runs the shutdown hooks on the main thread wherever the signal caught it;
a node caught holding a lock that a hook or a thread the hooks wait for needs then hangs until
roslaunch kills it. Run from a thread, the shutdown closes the node's topics while its main loop may
still be publishing: rospy then raises "publish() to a closed topic", which :func:`run_node` (the
scripts' wrapper around ``main``) takes for what it is, the end of the node, not an error. And one
message of rospy's is not a warning here (:class:`TeardownRace`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import xmlrpc.client
from collections.abc import Callable

import rosgraph
import rosgraph.names

from ..errors import EXIT_BAD_INPUT

# The master answers getPid in milliseconds; a host that does not answer at all is no master.
MASTER_TIMEOUT_S = 3.0

PARAMS_NOTE = ("Private parameters are set as _name:=value on the command line (rosrun) or with <param> "
               "in a launch file.")


def node_parser(prog: str, doc: str) -> argparse.ArgumentParser:
    """A parser whose help is the module's docstring: its first paragraph, then the parameter list."""
    first, _, rest = doc.strip().partition("\n\n")
    return argparse.ArgumentParser(prog=prog, description=" ".join(first.split()),
                                   epilog=f"{rest.rstrip()}\n\n{PARAMS_NOTE}",
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def own_args(argv: list[str]) -> list[str]:
    """The arguments that are not ROS remappings (argv without the program name)."""
    return [a for a in argv if not rosgraph.names.is_legal_remap(a)]


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout_s: float):
        super().__init__()
        self.timeout_s = timeout_s

    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = self.timeout_s
        return connection


def master_error(caller: str, argv: list[str] | None = None, timeout_s: float = MASTER_TIMEOUT_S) -> str | None:
    """Why the ROS master cannot be reached (None when it answers within ``timeout_s``)."""
    try:
        uri = rosgraph.get_master_uri(argv=sys.argv if argv is None else argv)
    except ValueError as err:
        return str(err)
    proxy = xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport(timeout_s))
    try:
        code, message, _ = proxy.getPid(caller)
    except (TimeoutError, OSError, xmlrpc.client.Error) as err:
        reason = "no answer" if isinstance(err, TimeoutError) else str(err)
        return (f"no ROS master at {uri} ({reason}); start one with roscore, run this through roslaunch, "
                f"or set ROS_MASTER_URI")
    if code != 1:
        return f"the ROS master at {uri} refused: {message}"
    return None


def require_master(prog: str, argv: list[str] | None = None, timeout_s: float = MASTER_TIMEOUT_S) -> None:
    """Exit with status 2 and one line when the master does not answer."""
    error = master_error(f"/{prog}", argv, timeout_s)
    if error is not None:
        print(f"{prog}: error: {error}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def start_node(prog: str, doc: str, argv: list[str] | None = None,
               parser: argparse.ArgumentParser | None = None) -> argparse.Namespace:
    """Parse the command line (``--help`` prints and exits 0), then require the master (else exit 2).

    ``argv`` excludes the program name (``sys.argv[1:]`` by default). Without ``parser``, the node
    takes no options of its own and its help is ``doc``.
    """
    argv = sys.argv[1:] if argv is None else argv
    args = (parser or node_parser(prog, doc)).parse_args(own_args(argv))
    require_master(prog, argv)
    return args


def run_node(main: Callable[[], int]) -> int:
    """``main()``'s exit status; a ROS exception raised because rospy is shutting down ends it quietly."""
    import rospy

    try:
        return main()
    except (rospy.ROSException, rospy.ROSInterruptException):
        if rospy.core.is_shutdown_requested():
            return 0  # a publish or sleep that raced the shutdown: nothing was left to do
        raise


class TeardownRace(logging.Filter):
    """rospy's WARN for a connection that closed before it said who it was, made a DEBUG line.

    At the end of a launch roslaunch stops the nodes one by one; a node still up may then accept a
    connection from one being killed, which closes before its handshake header, and rospy warns
    "Inbound TCP/IP connection failed: connection from sender terminated before handshake header
    received" (rospy/impl/tcpros_base.py; it skips the warning only once the receiving node itself is
    shutting down). Nothing was lost and nothing can be done about it, so on a clean run it is not a
    warning; rospy still writes the traceback to the node's log file.
    """

    MESSAGE = "Inbound TCP/IP connection failed: connection from sender terminated before handshake header"

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno == logging.WARNING and record.getMessage().startswith(self.MESSAGE):
            record.levelno, record.levelname = logging.DEBUG, "DEBUG"
        return True


def init_node(name: str, **kwargs) -> None:
    """``rospy.init_node(name, **kwargs)``; SIGINT and SIGTERM then shut rospy down from a thread."""
    import rospy

    rospy.init_node(name, disable_signals=True, **kwargs)
    logging.getLogger("rosout").addFilter(TeardownRace())  # the logger rospy.logwarn writes to
    caught: list[int] = []
    wake = threading.Event()

    def on_signal(signum, _frame):
        caught.append(signum)
        wake.set()

    def shut_down() -> None:
        wake.wait()
        rospy.signal_shutdown(f"signal {signal.Signals(caught[0]).name}")

    threading.Thread(target=shut_down, name="shutdown-on-signal", daemon=True).start()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
