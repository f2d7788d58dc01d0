"""Two robots pass their peer check in the same loop on the same node: exactly one runs it.

Real ZeroMQ transports; the only help the test gives is to hold each robot's incoming messages back
for its first cycles, so both claim before either has heard of the other's claim (the window the
paper's peer check leaves open).
"""

import time

import pytest

from multi_robot_task_tree.analysis.executions import executions_from_events
from multi_robot_task_tree.behaviours.base import inverse_horizontal_distance
from multi_robot_task_tree.behaviours.kinematic import KinematicExecutor
from multi_robot_task_tree.behaviours.kinematic_world import KinematicWorld
from multi_robot_task_tree.behaviours.motion import MotionModel, RobotTiming
from multi_robot_task_tree.peers.transport import Endpoint, PeerTransport, free_ports
from multi_robot_task_tree.robot.clocks import ScaledClock
from multi_robot_task_tree.robot.controller import Controller, ControllerParams
from multi_robot_task_tree.tree.loader import parse_task

pytestmark = pytest.mark.slow  # two controllers over real ZeroMQ


class HeldLink:
    """A real transport whose incoming messages can be held back, then delivered all at once."""

    def __init__(self, transport):
        self.transport = transport
        self.hold = True
        self.held: list[dict] = []

    def send(self, msg, to=None):
        self.transport.send(msg, to=to)

    def poll(self, timeout_s=0.0):
        self.held += self.transport.poll(timeout_s if not self.hold else 0.0)
        if self.hold:
            return []
        out, self.held = self.held, []
        return out


def make_team(task_doc, grippers, objects):
    tree_doc = parse_task(task_doc)
    names = list(grippers)
    ports = free_ports(len(names))
    endpoints = [Endpoint(n, "127.0.0.1", p) for n, p in zip(names, ports, strict=True)]
    clock = ScaledClock(time.time())
    world = KinematicWorld.for_points(grippers, objects, clock.now,
                                      MotionModel(generic=RobotTiming.straight_lines(2.0, 0.05)))
    controllers = []
    for me in endpoints:
        transport = PeerTransport(me, [e for e in endpoints if e is not me])
        link = HeldLink(transport)
        executor = KinematicExecutor(me.robot, world)
        tree = parse_task(task_doc)
        controllers.append(Controller(
            me.robot, tree, names, link, executor,
            potential=lambda leaf, g, ex=executor: inverse_horizontal_distance(g, ex.object_position(leaf.obj)),
            place_of=lambda leaf: (0.0, 0.0, 0.65), params=ControllerParams(loop_hz=50, allocation="paper"), team_clock=clock))
        controllers[-1].events = []
        controllers[-1].on_event = controllers[-1].events.append
    for c in controllers:
        assert c.link.transport.wait_connected(5.0), "transports did not connect"
    return tree_doc, controllers


def sync(controllers):
    """Let the robots exchange hello and digest first, as they do before a run starts."""
    for c in controllers:
        c.link.hold = False
    deadline = time.monotonic() + 5
    while not all(m.synced for c in controllers for m in c.team.values()):
        assert time.monotonic() < deadline, "robots did not exchange digests"
        for c in controllers:
            c.keep_alive(0.01)
    for c in controllers:
        c.link.hold = True


def run_race(controllers):
    sync(controllers)
    # Both robots step with nothing delivered until each has a claim in flight: both passed the check.
    for _ in range(50):
        for c in controllers:
            c.step()
        if all(c.claims.own is not None for c in controllers):
            break
    pending = [(c.robot, c.claims.own.node) for c in controllers if c.claims.own is not None]
    assert len(pending) == len(controllers), f"expected every robot to claim in the same loop: {pending}"
    time.sleep(0.1)  # let every claim reach the other side
    for c in controllers:
        c.link.hold = False
    deadline = time.monotonic() + 10
    while not all(c.complete and not c.busy for c in controllers) and time.monotonic() < deadline:
        for c in controllers:
            c.step()
        time.sleep(0.005)
    for c in controllers:
        c.link.transport.close()
    return pending, [e.to_dict() for e in executions_from_events([e for c in controllers for e in c.events])]


@pytest.mark.parametrize("grippers", [
    {"pr2": (-0.3, 0.0, 0.85), "baxter": (0.3, 0.0, 0.85)},  # equal potentials: the tie rule decides
    {"pr2": (-0.2, 0.0, 0.85), "baxter": (0.4, 0.0, 0.85)},  # pr2 nearer
    {"pr2": (-0.4, 0.0, 0.85), "baxter": (0.2, 0.0, 0.85)},  # baxter nearer
])
def test_same_node_same_loop_exactly_one_runs_it(grippers):
    _, controllers = make_team({"name": "one", "root": {"AND": ["PickAndPlace(Cup)"]}}, grippers,
                               {"Cup": (0.0, 0.1, 0.65)})
    pending, executions = run_race(controllers)
    assert {node for _, node in pending} == {"0.0"}
    assert [e["behavior"] for e in executions] == ["PickAndPlace(Cup)"], executions
    assert all(c.complete for c in controllers)
    expected = min(grippers, key=lambda r: (abs(grippers[r][0]), r))  # higher potential, then name
    assert executions[0]["robot"] == expected


def test_two_children_of_one_or_same_loop_only_one_runs():
    grippers = {"pr2": (-0.3, 0.2, 0.85), "baxter": (0.3, -0.2, 0.85)}
    objects = {"Meat": (-0.3, 0.2, 0.65), "Lettuce": (0.3, -0.2, 0.65)}
    _, controllers = make_team({"name": "or", "root": {"OR": ["PickAndPlace(Meat)", "PickAndPlace(Lettuce)"]}},
                               grippers, objects)
    pending, executions = run_race(controllers)
    assert sorted(node for _, node in pending) == ["0.0", "0.1"]  # each claimed its own alternative
    assert len(executions) == 1, executions
    assert all(c.complete for c in controllers)
